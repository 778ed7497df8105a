"""Fixed-step integrators for ``dy/dt = f(t, y)``, named precisely.

``rk4`` is the classical fourth-order Runge-Kutta method (weights 1/6, 1/3, 1/3, 1/6; not the
3/8 rule); ``euler`` is forward Euler. Both are pure functions of tensors and ``torch.compile``
friendly. The paper integrates neurons and body together with RK4 (section 4.1).

**With noise** (beyond the paper). A noise block (:class:`~neurobody.blocks.noise.OrnsteinUhlenbeck`)
holds the Wiener increment of the current step as discrete state, ``xi_n = dW_n / dt`` with
``dW_n ~ N(0, dt)``, drawn by its discrete update after each step, so the right-hand side is the
deterministic one plus ``G xi_n`` and is constant in the noise over the step. The integrators
are unchanged, and on the resulting SDE ``dy = f(y) dt + G dW`` (additive noise: ``G`` constant,
here nonzero only in the noise block's own state ``eta``):

* ``"euler"`` is exactly **Euler-Maruyama**, ``y + f(y) dt + G dW_n``: strong order 1 (additive
  noise) and weak order 1;
* ``"rk4"`` is classical RK4 applied to ``y' = f(y) + G dW_n / dt`` with the increment held
  over the four stages (a Wong-Zakai, piecewise-linear Wiener path): **strong order 1 and weak
  order 1** for additive noise. It omits the iterated integral ``int (W(s) - W(t_n)) ds``
  (approximated by ``dW_n dt / 2``), which caps the strong order at 1 (Clark and Cameron), and
  its weak error has the term ``f''(G, G) dt**2 / 12`` per step. Where the drift is linear (an
  Ornstein-Uhlenbeck process alone) the weak error is of order 2: the stationary variance is
  ``sigma**2 dt Q**2 / (1 - R**2)`` with RK4's ``R = 1 - a + a**2/2 - a**3/6 + a**4/24`` and
  ``Q = 1 - a/2 + a**2/6 - a**3/24`` (``a = theta dt``), ``sigma**2 / (2 theta) (1 - a**2/12 +
  ...)``, against Euler-Maruyama's ``sigma**2 / (2 theta) / (1 - a/2)``
  (``tests/core/test_noise_schemes.py`` measures both). With noise that is not additive the held
  increment converges to the Stratonovich solution (Wong-Zakai), Euler-Maruyama to Ito's; the
  noise blocks of :mod:`neurobody.blocks` keep it additive by entering the circuit through an
  Ornstein-Uhlenbeck state.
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
