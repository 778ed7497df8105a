"""Bodies for neurobody: native ODE bodies integrated in the same RK4 state as the neurons."""

from .massspring import MassSpring

__all__ = ["MassSpring"]
