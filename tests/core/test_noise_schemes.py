"""The integrators with a noise block's held increment (:mod:`neurobody.integrators`, "With
noise"): on an Ornstein-Uhlenbeck process ``d eta = -theta eta dt + sigma dW``, ``"euler"`` is
Euler-Maruyama and ``"rk4"`` is RK4 with ``dW / dt`` held over the step. Their stationary
variances are known in closed form for any ``a = theta dt``: Euler-Maruyama's
``sigma**2 / (2 theta) / (1 - a / 2)`` (a weak error of order 1) and the held-increment RK4's
``sigma**2 dt Q**2 / (1 - R**2)`` (``R``, ``Q`` RK4's polynomials; an error of order ``a**2`` on
this linear drift). Each is measured over 4000 systems at 10 times 1 s apart (40,000 samples of
correlation below 0.01: a relative tolerance of ``5 sqrt(2 / 40000)`` = 3.5%)."""

from __future__ import annotations

import math

import pytest
import torch

from neurobody import Circuit, Simulator
from neurobody.blocks.noise import OrnsteinUhlenbeck
from neurobody.integrators import euler_step, rk4_step

THETA, SIGMA, DT = 5.0, 1.0, 0.1
A = THETA * DT
EXACT = SIGMA**2 / (2 * THETA)
R = 1 - A + A**2 / 2 - A**3 / 6 + A**4 / 24
Q = 1 - A / 2 + A**2 / 6 - A**3 / 24
PREDICTED = {"euler": EXACT / (1 - A / 2), "rk4": SIGMA**2 * DT * Q**2 / (1 - R**2)}
TOLERANCE = 5 * math.sqrt(2 / 40000)


def stationary_variance(method: str) -> float:
    circuit = Circuit({"ou": OrnsteinUhlenbeck(1, sigma=SIGMA, theta=THETA, dt=DT, seed=21)})
    sim = Simulator(circuit, DT, method=method, record=["ou.eta"], every=10, progress=False)
    eta = sim.run(circuit.initial_state(4000), 11.0).records["ou", "eta"][:, 2:, 0]  # after 2 s
    return float(eta.pow(2).mean())


@pytest.mark.parametrize("method", ["euler", "rk4"])
def test_stationary_variance_of_each_scheme(method):
    got = stationary_variance(method)
    assert abs(got / PREDICTED[method] - 1) < TOLERANCE, (method, got, PREDICTED[method])
    if method == "euler":
        # Euler-Maruyama's first-order bias (a / 2 = 25%) is resolved
        assert got / EXACT - 1 > 0.2


def test_the_held_increment_is_the_integrators_own_step():
    """A step with the increment held is the plain integrator on ``f + G dW / dt``:
    Euler-Maruyama's ``y + f dt + G dW`` exactly, RK4's polynomial in ``a`` (``R y + Q sigma dW``)."""
    y, dw = torch.tensor([0.7], dtype=torch.float64), torch.tensor([0.03], dtype=torch.float64)

    def f(t, y):
        return -THETA * y + SIGMA * dw / DT

    torch.testing.assert_close(euler_step(f, 0.0, y, DT), y - THETA * y * DT + SIGMA * dw, rtol=1e-15, atol=0)
    torch.testing.assert_close(rk4_step(f, 0.0, y, DT), R * y + Q * SIGMA * dw, rtol=1e-14, atol=0)
