"""The paper's experiments as library code: each a function with typed settings (frozen
dataclasses) and a typed result (:class:`~neurobody.experiments.results.Result`) that saves to and
loads from JSON. The recipes in ``recipes/`` are thin command lines around them.

* :mod:`~neurobody.experiments.massspring` -- the mass-spring with the paper's circuit around it;
* :mod:`~neurobody.experiments.landscape` -- Figures 3-4 (:func:`landscape_study`);
* :mod:`~neurobody.experiments.exploration` -- Figures 6-9, Figure 8's procedure and the claims'
  verdicts (:func:`exploration_study`);
* :mod:`~neurobody.experiments.sweep` -- the paper's ambiguous readings side by side;
* :mod:`~neurobody.experiments.lock`, :mod:`~neurobody.experiments.wander`,
  :mod:`~neurobody.experiments.aspiration`, :mod:`~neurobody.experiments.calibrate` -- whether a
  wave can be left, how far the phases wander at fixed mu, E_d through a run, and the CMA-ES fit
  of the open parameters;
* :mod:`~neurobody.experiments.robot_registry` -- the MuJoCo robots by name
  (:func:`~neurobody.experiments.robot_registry.load_robot`), and
  :mod:`~neurobody.experiments.robot_engine` -- the exploration engine the robot studies share
  (checkpointed segments, exact replays, video);
* :mod:`~neurobody.experiments.robots` -- the robots' exploration with and without learning
  (Figures 11-16), :mod:`~neurobody.experiments.damage` -- re-adaptation after damage,
  :mod:`~neurobody.experiments.evolution` -- a CMA-ES baseline against the exploration at equal
  simulated time (its episodes: :mod:`~neurobody.experiments.episodes`),
  :mod:`~neurobody.experiments.cheetah` -- dm_control's cheetah (these import dm_control, so
  are not imported here);
* :mod:`~neurobody.experiments.runs`, :mod:`~neurobody.experiments.results` -- what they share;
  :mod:`~neurobody.experiments.cli` -- the one command-line layer: options built from the
  settings dataclasses and ``--config`` files.

This layer may use ``bodies`` and :mod:`neurobody.analysis`; the core (the rest of
``neurobody``) imports neither.
"""

from .exploration import ExplorationSettings, ExplorationStudy, exploration_study
from .landscape import LandscapeSettings, LandscapeStudy, landscape_study
from .massspring import massspring_circuit
from .results import Result
from .runs import Stepping
from .sweep import SweepResult, SweepSettings, sweep

__all__ = [
    "ExplorationSettings",
    "ExplorationStudy",
    "LandscapeSettings",
    "LandscapeStudy",
    "Result",
    "Stepping",
    "SweepResult",
    "SweepSettings",
    "exploration_study",
    "landscape_study",
    "massspring_circuit",
    "sweep",
]
