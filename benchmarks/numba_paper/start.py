"""The numba reference's initial state (the CPGs on the isolated limit cycle at given
phases), trajectories and its step rate (:func:`benchmark`)."""

from __future__ import annotations

import math

import numba
import numpy as np

from .equations import run, signals
from .parameters import (
    P_A,
    P_B,
    P_C,
    P_DELTA,
    P_TAU,
    P_XT,
    P_YT,
    P_ZMAX,
    PAPER_CENTERS,
    PAPER_HEIGHTS,
    PERIOD,
    TWO_PI,
    anchors,
    make_params,
    state_size,
    unpack,
)


@numba.njit(cache=False, error_model="numpy")
def _isolated_orbit(params, dt, n_settle, n_keep):
    """``[n_keep, 2]`` centred states of the isolated CPG (eqs 1-3 with I = 0, z = z_max), by RK4
    from ``(1, 0)`` after ``n_settle`` steps of ``dt``."""
    c, a, b, delta, tau, z = params[P_C], params[P_A], params[P_B], params[P_DELTA], params[P_TAU], params[P_ZMAX]
    xt, yt = params[P_XT], params[P_YT]
    out = np.empty((n_keep, 2))
    v = np.array([1.0, 0.0])
    k = np.empty((4, 2))
    for i in range(n_settle + n_keep):
        for st in range(4):
            h = 0.0 if st == 0 else (0.5 * dt if st < 3 else dt)
            xx = v[0] + (h * k[st - 1, 0] if st else 0.0) + xt
            yy = v[1] + (h * k[st - 1, 1] if st else 0.0) + yt
            k[st, 0] = (c * (xx - xx * xx * xx / 3.0 - yy + z) - delta * xx) / tau
            k[st, 1] = ((xx - b * yy + a) / c) / tau
        v[0] += dt / 6.0 * (k[0, 0] + 2.0 * (k[1, 0] + k[2, 0]) + k[3, 0])
        v[1] += dt / 6.0 * (k[0, 1] + 2.0 * (k[1, 1] + k[2, 1]) + k[3, 1])
        if i >= n_settle:
            out[i - n_settle] = v
    return out


def _isolated_cycle(params: np.ndarray, dt: float = 1e-3, settle: float = 200.0) -> tuple[np.ndarray, np.ndarray]:
    """Just over one period of the isolated CPG's limit cycle as ``(theta, xy)``, sorted by the
    angle-phase ``theta = wrap(atan2(y, x) + pi)`` of the centred state (it turns monotonically
    on this cycle). With delta's ``-delta x`` term kept, its period is T = 8.1128 and the mean of
    ``x^2`` about 1.393 (eq 6's ``p_bvp``)."""
    xy = _isolated_orbit(params, dt, int(settle / dt), int(1.05 * PERIOD / dt))
    theta = np.arctan2(xy[:, 1], xy[:, 0]) + np.pi
    theta = theta - TWO_PI * np.floor((theta + np.pi) / TWO_PI)
    order = np.argsort(theta)
    return theta[order], xy[order]


def limit_cycle_point(phases: np.ndarray, params: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The centred ``(x, y)`` on the isolated CPG's limit cycle at each angle-phase in ``phases``
    (``theta = wrap(atan2(y, x) + pi)``), linearly interpolated."""
    params = make_params() if params is None else params
    theta, xy = _isolated_cycle(params)
    ph = np.asarray(phases, dtype=np.float64)
    ph = ph - TWO_PI * np.floor((ph + np.pi) / TWO_PI)
    x = np.interp(ph, theta, xy[:, 0], period=TWO_PI)
    y = np.interp(ph, theta, xy[:, 1], period=TWO_PI)
    return x, y


def initial_state(
    phases: np.ndarray | None = None,
    *,
    x: np.ndarray | None = None,
    y: np.ndarray | None = None,
    params: np.ndarray | None = None,
    anchor_points: np.ndarray | None = None,
    weights: np.ndarray | None = None,
) -> np.ndarray:
    """The paper's initial state ``[B, D]``.

    The CPGs start either on the isolated limit cycle at the angle-phases ``phases`` ``[B, N]``
    (:func:`limit_cycle_point`) or at the given centred ``x``, ``y`` ``[B, N]``. Then ``A = B =
    0``, ``s_mean = I_mean = s(0)``, ``I_sq = 0``, ``mu = 0``, ``E_d = 0.1``, ``E = 0``,
    ``eta = 0``, ``W`` homosynaptic (``W_ij = 1`` if ``j // 2 == i``; or ``weights`` ``[N, 2N]``
    or ``[B, N, 2N]``), ``alpha_mean = alpha(0)``, ``S_mean = S(0)``, the mass at rest at the
    centre, ``phi = 0``, ``valid = 0``. ``anchor_points`` defaults to :func:`anchors` ``(N)``.
    """
    params = make_params() if params is None else np.asarray(params, dtype=np.float64)
    if phases is not None:
        if x is not None or y is not None:
            raise ValueError("give either phases or x and y, not both")
        x, y = limit_cycle_point(np.atleast_2d(phases), params)
    elif x is None or y is None:
        raise ValueError("give phases [B, N] or both x and y [B, N]")
    x, y = np.atleast_2d(np.asarray(x, dtype=np.float64)), np.atleast_2d(np.asarray(y, dtype=np.float64))
    batch, n = x.shape
    if n < 2:
        raise ValueError(f"the system needs at least 2 muscles, got {n}")
    anc = anchors(n) if anchor_points is None else np.asarray(anchor_points, dtype=np.float64)
    state = np.zeros((batch, state_size(n)))
    v = unpack(state, n)
    v["x"][:] = x
    v["y"][:] = y
    v["E_d"][:] = 0.1
    if weights is None:
        weights = (np.arange(2 * n)[None, :] // 2 == np.arange(n)[:, None]).astype(np.float64)
    v["W"][:] = weights
    sig = signals(state, params, anc, np.zeros((0, n - 1)), np.zeros(0))
    v["s_mean"][:] = sig["s"]
    v["I_mean"][:] = sig["s"]
    v["alpha_mean"][:] = sig["alpha"]
    v["S_mean"][:] = sig["S"]
    return state


def trajectory(state, params, anchor_points, centers, heights, n_records, every, dt) -> np.ndarray:
    """Advance ``state`` in place and return ``[n_records + 1, B, D]``: the state now and after
    each of ``n_records`` blocks of ``every`` steps."""
    out = np.empty((n_records + 1, *state.shape))
    out[0] = state
    for i in range(n_records):
        run(state, params, anchor_points, centers, heights, every, dt)
        out[i + 1] = state
    return out


def benchmark(batch: int, n_steps: int, n: int = 3, dt: float = 1e-3, repeats: int = 3) -> float:
    """System-steps per second of :func:`run` for ``batch`` systems (best of ``repeats``, after JIT warm-up)."""
    import time

    rng = np.random.default_rng(0)
    state = initial_state(rng.uniform(-math.pi, math.pi, size=(batch, n)))
    params, anc = make_params(), anchors(n)
    centers = PAPER_CENTERS if n == 3 else rng.uniform(-math.pi, math.pi, size=(4, n - 1))
    run(state, params, anc, centers, PAPER_HEIGHTS, 1, dt)  # compile
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        run(state, params, anc, centers, PAPER_HEIGHTS, n_steps, dt)
        best = min(best, time.perf_counter() - t0)
    return batch * n_steps / best
