"""Fixed-step integrators for ``dy/dt = f(t, y)``, named precisely.

``rk4`` is the classical fourth-order Runge-Kutta method (weights 1/6, 1/3, 1/3, 1/6; not the
3/8 rule); ``euler`` is forward Euler. Both are pure functions of tensors and ``torch.compile``
friendly. The paper integrates neurons and body together with RK4 (section 4.1).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from torch import Tensor

__all__ = ["rk4_step", "euler_step", "INTEGRATORS", "Integrator", "get_integrator"]

RHS = Callable[[Tensor, Tensor], Tensor]


class Integrator(Protocol):
    """One step ``y(t) -> y(t + dt)``."""

    def __call__(self, f: RHS, t: Tensor | float, y: Tensor, dt: float) -> Tensor: ...


def rk4_step(f: RHS, t: Tensor | float, y: Tensor, dt: float) -> Tensor:
    """One step of the classical fourth-order Runge-Kutta method (global error O(dt^4))."""
    half = 0.5 * dt
    k1 = f(t, y)
    k2 = f(t + half, y + half * k1)
    k3 = f(t + half, y + half * k2)
    k4 = f(t + dt, y + dt * k3)
    return y + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def euler_step(f: RHS, t: Tensor | float, y: Tensor, dt: float) -> Tensor:
    """One step of forward Euler (global error O(dt))."""
    return y + dt * f(t, y)


INTEGRATORS: dict[str, Integrator] = {"rk4": rk4_step, "euler": euler_step}


def get_integrator(name: str) -> Integrator:
    """The integrator called ``name`` (``"rk4"`` or ``"euler"``)."""
    try:
        return INTEGRATORS[name]
    except KeyError:
        raise ValueError(f"unknown integrator {name!r}; choose one of {', '.join(INTEGRATORS)}") from None
