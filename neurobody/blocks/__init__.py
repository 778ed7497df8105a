"""The neural building blocks of Shim & Husbands (2015), one module per block family.

* :mod:`.cpg` -- extended BVP oscillators, eqs (1)-(3), and their limit cycle;
* :mod:`.sam` -- the sensor adaptation module, eqs (4)-(7);
* :mod:`.bifurcation` -- performance-driven bifurcation, eqs (8)-(10);
* :mod:`.plasticity` -- reflex weight learning, eqs (11)-(12);
* :mod:`.archive` -- an archive of the best stable visits, the Darwinian variant (beyond the paper);
* :mod:`.motor` -- alpha motor neurons, eq (17), and motor noise on their commands;
* :mod:`.afferents` -- spindle afferents, eqs (18)-(19), the Golgi tendon organ signal, and sensor noise;
* :mod:`.noise` -- a counter-based generator per system and the Ornstein-Uhlenbeck process (beyond the paper);
* :mod:`.performance` -- the phase landscape, eqs (20)-(23), and the speed, eqs (24)-(25);
* :mod:`.phase` -- phase differences of the CPGs (section 4.1);
* :mod:`.filters` -- low-pass filters (every running average);
* :mod:`.held` -- a value written from outside between steps (an agent's action);
* :mod:`.constants` -- the paper's constants.
"""

from . import constants
from .afferents import MuscleAfferents, SensorNoise, golgi_tension
from .archive import VisitArchive, fitness_weights, migrate
from .bifurcation import BifurcationController
from .constants import *  # noqa: F403 (the names of constants.__all__, re-exported below)
from .cpg import CPG, LimitCycle, limit_cycle, phase_angle, wrap_angle
from .filters import LowPass, lowpass
from .held import HeldInput
from .motor import AlphaMotorNeuron, MotorNoise, homosynaptic_weights
from .noise import OrnsteinUhlenbeck
from .performance import PAPER_CENTERS, PAPER_HEIGHTS, LandscapePerformance, SpeedPerformance, landscape
from .phase import PhaseMonitor
from .plasticity import ReflexPlasticity
from .sam import SAM

__all__ = [
    "HeldInput",
    "CPG",
    "LimitCycle",
    "limit_cycle",
    "phase_angle",
    "wrap_angle",
    "SAM",
    "BifurcationController",
    "ReflexPlasticity",
    "VisitArchive",
    "fitness_weights",
    "migrate",
    "AlphaMotorNeuron",
    "MotorNoise",
    "OrnsteinUhlenbeck",
    "SensorNoise",
    "homosynaptic_weights",
    "MuscleAfferents",
    "golgi_tension",
    "LandscapePerformance",
    "SpeedPerformance",
    "landscape",
    "PAPER_CENTERS",
    "PAPER_HEIGHTS",
    "PhaseMonitor",
    "LowPass",
    "lowpass",
    *constants.__all__,
]
