"""Analysis of recorded runs: phase space and landscapes, stable-regime visits and their
statistics, the landscape deformation by reflex learning (Figure 8), and the largest Lyapunov
exponent."""

from . import landscape_learning, lyapunov, phase_space, visits

# each submodule's public names (its __all__), listed once there
from .landscape_learning import *  # noqa: F403
from .lyapunov import *  # noqa: F403
from .phase_space import *  # noqa: F403
from .visits import *  # noqa: F403

__all__ = [*phase_space.__all__, *landscape_learning.__all__, *lyapunov.__all__, *visits.__all__]
