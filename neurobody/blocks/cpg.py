"""Central pattern generator: extended BVP (FitzHugh-Nagumo) oscillators, eqs (1)-(3).

Each CPG unit ``i`` integrates, in the centred coordinates ``x = x^cpg``, ``y = y^cpg``,

    tau dx/dt = c (X - X^3/3 - Y + z) + delta (I - X)       (1)
    tau dy/dt = (X - b Y + a) / c + eps I                    (2)
    X = x + x_T,  Y = y + y_T                                (3)

where ``I`` is the unit's sensory input from its SAM (eq 5) and ``z`` the global control
parameter (eq 8). Reading: the ``-delta X`` term of eq (1) acts on the uncentred ``X``, as printed;
with ``I = 0`` and ``z = 0.73`` this reproduces the paper's ``x_T``, ``y_T`` (the cycle's mean is
the origin) and ``p_bvp = 1.3932`` (its mean square), see :func:`limit_cycle`.

The phase of a unit is the angle of its centred state, ``wrap(atan2(y, x) + offset)``
(:func:`phase_angle`); the oscillation runs counter-clockwise, so the phase increases with time.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from ..block import Block, Port, TensorMap, check_positive, register_parameters
from ._checks import check_count
from .constants import BVP_A, BVP_B, BVP_C, BVP_DELTA, EPS_COUPLING, X_T, Y_T, Z_STABLE

__all__ = ["CPG", "LimitCycle", "limit_cycle", "phase_angle", "wrap_angle"]

TWO_PI = 2.0 * math.pi
#: Transient integrated before measuring the cycle, in units of tau.
_TRANSIENT = 100.0
#: How long to look for two upward zero crossings after the transient, in units of tau.
_SEARCH = 100.0
#: The parameters that shape the limit cycle (tau only rescales time).
_SHAPE = ("a", "b", "c", "delta", "x_t", "y_t")


def wrap_angle(a: Tensor) -> Tensor:
    """``a`` wrapped to ``[-pi, pi)``."""
    return torch.remainder(a + math.pi, TWO_PI) - math.pi


def phase_angle(x: Tensor, y: Tensor, offset: Tensor | float) -> Tensor:
    """The phase ``wrap(atan2(y, x) + offset)`` of centred oscillator states."""
    return wrap_angle(torch.atan2(y, x) + offset)


@dataclass(frozen=True)
class LimitCycle:
    """The isolated oscillator's limit cycle (``I = 0``), sampled over exactly one period.

    Attributes:
        period: the period in s, from interpolated upward zero crossings of ``x``.
        x, y: the centred state at ``M`` equally spaced times covering one period (read-only),
            starting at an upward zero crossing of ``x``.
        mean_square_x: the time average of ``x^2`` over the period (eq 6's ``p_bvp``).
        mean_x: the time average of ``x`` (zero when ``x_T`` centres the cycle).
    """

    period: float
    x: np.ndarray
    y: np.ndarray
    mean_square_x: float
    mean_x: float


@functools.lru_cache(maxsize=64)
def limit_cycle(
    tau: float = 1.0,
    a: float = BVP_A,
    b: float = BVP_B,
    c: float = BVP_C,
    delta: float = BVP_DELTA,
    x_t: float = X_T,
    y_t: float = Y_T,
    z: float = Z_STABLE,
    dt: float = 1e-3,
) -> LimitCycle:
    """The limit cycle of one isolated CPG unit (eqs 1-3 with ``I = 0``).

    Integrated with classical RK4 in float64 at step ``dt`` from ``(x, y) = (2, 0)``: a transient
    of ``100 tau``, then two upward zero crossings of ``x`` (linearly interpolated) give the
    period, then one period is sampled from the second crossing with the step ``period / M``,
    ``M = round(period / dt)``. Cached.

    Raises:
        ValueError: a non-positive ``tau``, ``c`` or ``dt``, or no oscillation found.
    """
    check_positive(tau=tau, c=c, dt=dt)

    def f(x: float, y: float) -> tuple[float, float]:
        big_x, big_y = x + x_t, y + y_t
        return (c * (big_x - big_x**3 / 3.0 - big_y + z) - delta * big_x) / tau, (big_x - b * big_y + a) / (c * tau)

    def step(x: float, y: float, h: float) -> tuple[float, float]:
        k1x, k1y = f(x, y)
        k2x, k2y = f(x + 0.5 * h * k1x, y + 0.5 * h * k1y)
        k3x, k3y = f(x + 0.5 * h * k2x, y + 0.5 * h * k2y)
        k4x, k4y = f(x + h * k3x, y + h * k3y)
        return x + h / 6.0 * (k1x + 2.0 * (k2x + k3x) + k4x), y + h / 6.0 * (k1y + 2.0 * (k2y + k3y) + k4y)

    x, y = 2.0, 0.0
    for _ in range(round(_TRANSIENT * tau / dt)):
        x, y = step(x, y, dt)
    crossings: list[tuple[float, float, float, float]] = []  # (time, fraction, x, y before)
    for k in range(round(_SEARCH * tau / dt)):
        xn, yn = step(x, y, dt)
        if x < 0.0 <= xn:
            frac = -x / (xn - x)
            crossings.append(((k + frac) * dt, frac, x, y))
            if len(crossings) == 2:
                break
        x, y = xn, yn
    else:
        raise ValueError(
            f"no oscillation found within {_SEARCH:g} tau after the transient"
            f" (z={z}, a={a}, b={b}, c={c}, delta={delta}, x_t={x_t}, y_t={y_t})"
        )
    period = crossings[1][0] - crossings[0][0]
    _, frac, x, y = crossings[1]
    x, y = step(x, y, frac * dt)
    m = round(period / dt)
    h = period / m
    xs, ys = np.empty(m), np.empty(m)
    for k in range(m):
        xs[k], ys[k] = x, y
        x, y = step(x, y, h)
    xs.setflags(write=False)
    ys.setflags(write=False)
    return LimitCycle(period=period, x=xs, y=ys, mean_square_x=float(np.mean(xs**2)), mean_x=float(np.mean(xs)))


def _place_on_cycle(cycle: LimitCycle, phase: Tensor, offset: Tensor) -> tuple[Tensor, Tensor]:
    """The points of the sampled cycle whose phase is ``phase`` (1-D float64 tensors).

    Each point is where the ray at angle ``phase - offset`` meets the chord between the two
    samples that bracket it, so its phase is exact and it lies on the cycle to the chord's sag.
    """
    px, py = torch.tensor(cycle.x), torch.tensor(cycle.y)
    m = px.shape[0]
    raw = torch.atan2(py, px)
    steps = wrap_angle(torch.diff(raw, append=raw[:1]))
    psi = raw[0] + torch.cat([torch.zeros(1, dtype=raw.dtype), torch.cumsum(steps, 0)])
    if not bool((steps > 0).all()) or abs(float(psi[-1] - psi[0]) - TWO_PI) > 1e-9:
        raise ValueError("the limit cycle does not wind once counter-clockwise around the origin; check x_t, y_t")
    ray = phase - offset
    target = psi[0] + torch.remainder(ray - psi[0], TWO_PI)
    k = (torch.searchsorted(psi, target, right=True) - 1).clamp(0, m - 1)
    x0, y0, x1, y1 = px[k], py[k], px[(k + 1) % m], py[(k + 1) % m]
    ux, uy = torch.cos(ray), torch.sin(ray)
    s = -(ux * y0 - uy * x0) / (ux * (y1 - y0) - uy * (x1 - x0))
    return x0 + s * (x1 - x0), y0 + s * (y1 - y0)


class CPG(Block):
    """``n`` uncoupled extended BVP oscillators, eqs (1)-(3).

    Args:
        n: number of units (one per muscle).
        tau: time constant (> 0).
        a, b, c: the BVP parameters (``c > 0``).
        delta: the coupling of ``I`` into eq (1).
        eps_coupling: the coupling ``epsilon`` of ``I`` into eq (2).
        x_t, y_t: the centring offsets of eq (3).
        initial_phase: each unit's phase at ``t = 0`` (float, ``[B]`` or ``[B, n]``).
        phase_offset: the offset of :func:`phase_angle` (``pi``: phase 0 is on the negative
            ``x`` axis).

    Every parameter may be a float, ``[B]`` or ``[B, n]``.

    Ports: inputs ``I`` (n,) (the SAM's ``I(s)``) and ``z`` (1,); states ``x``, ``y`` (n,), the
    centred ``x^cpg``, ``y^cpg``; outputs ``x``, ``y`` (n,) (state only).

    Initial state: each unit on the isolated limit cycle (``I = 0``, ``z = Z_STABLE``) at the
    point whose phase is ``initial_phase``.
    """

    def __init__(
        self,
        n: int,
        tau: float | Tensor = 1.0,
        a: float | Tensor = BVP_A,
        b: float | Tensor = BVP_B,
        c: float | Tensor = BVP_C,
        delta: float | Tensor = BVP_DELTA,
        eps_coupling: float | Tensor = EPS_COUPLING,
        x_t: float | Tensor = X_T,
        y_t: float | Tensor = Y_T,
        initial_phase: float | Tensor = 0.0,
        phase_offset: float | Tensor = math.pi,
    ) -> None:
        super().__init__()
        check_count(n=n)
        check_positive(tau=tau, c=c)
        self.n = n
        register_parameters(
            self,
            n,
            tau=tau,
            a=a,
            b=b,
            c=c,
            delta=delta,
            eps_coupling=eps_coupling,
            x_t=x_t,
            y_t=y_t,
            initial_phase=initial_phase,
            phase_offset=phase_offset,
        )
        self.state_ports = (Port("x", (n,)), Port("y", (n,)))
        self.input_ports = (Port("I", (n,)), Port("z", (1,)))
        self.output_ports = (Port("x", (n,), feedthrough=False), Port("y", (n,), feedthrough=False))

    def derivative(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        big_x = state["x"] + self.x_t
        big_y = state["y"] + self.y_t
        drive = inputs["I"]
        dx = self.c * (big_x - big_x**3 / 3.0 - big_y + inputs["z"]) + self.delta * (drive - big_x)
        dy = (big_x - self.b * big_y + self.a) / self.c + self.eps_coupling * drive
        return {"x": dx / self.tau, "y": dy / self.tau}

    def state_output(self, state: TensorMap) -> dict[str, Tensor]:
        return {"x": state["x"], "y": state["y"]}

    def initial_state(self, batch: int, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
        shape = (batch, self.n)

        def flat(name: str) -> Tensor:
            return torch.broadcast_to(getattr(self, name), shape).reshape(-1).to("cpu", torch.float64)

        params = torch.stack([flat(name) for name in _SHAPE], dim=1)
        phase, offset = flat("initial_phase"), flat("phase_offset")
        combos, which = torch.unique(params, dim=0, return_inverse=True)
        x, y = torch.empty_like(phase), torch.empty_like(phase)
        for g, combo in enumerate(combos.tolist()):
            sel = which == g
            cycle = limit_cycle(**dict(zip(_SHAPE, combo, strict=True)))
            x[sel], y[sel] = _place_on_cycle(cycle, phase[sel], offset[sel])
        return {
            "x": x.reshape(shape).to(dtype=dtype, device=device),
            "y": y.reshape(shape).to(dtype=dtype, device=device),
        }
