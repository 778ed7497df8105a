"""The numba reference's equations: the signals of the closed loop (eqs 4-7, 13-19), the
performance (eqs 20-23), the right-hand side (eqs 1-3, 6-12) and :func:`run`, RK4 steps with
the phase update after each (section 3)."""

from __future__ import annotations

import math

import numba
import numpy as np

from .parameters import (
    P_A,
    P_B,
    P_C,
    P_DAMPING,
    P_DELTA,
    P_EPSILON,
    P_FEX,
    P_FEY,
    P_G,
    P_G_OFFSET,
    P_G_SLOPE,
    P_IB_GAIN,
    P_K0,
    P_MASS,
    P_MU_EPS,
    P_PBVP,
    P_REST,
    P_SIGMA2,
    P_SPINDLE_GAIN,
    P_TAU,
    P_TAU_D_DOWN,
    P_TAU_D_UP,
    P_TAU_E,
    P_TAU_ETA,
    P_TAU_H,
    P_TAU_MU,
    P_XT,
    P_YT,
    P_ZMAX,
    P_ZRANGE,
    TWO_PI,
    offsets,
)


@numba.njit(cache=False, error_model="numpy")
def _wrap(a):
    """Wrap an angle to [-pi, pi)."""
    return a - TWO_PI * math.floor((a + math.pi) / TWO_PI)


@numba.njit(cache=False, error_model="numpy")
def _signals(y, n, prm, anc, length, ldot, ex, ey, S, alpha, k, s, I):  # noqa: E741
    """The algebraic signals of one system at state row ``y``, written into the given arrays:
    muscle geometry (eq 15), afferents S (eqs 18-19), alpha (eq 17), stiffness k (eq 16), raw
    SAM signal s (eq 4, with S^Ib = (k/k0)(l - r)/r) and I(s) (eq 5)."""
    ox, _, oa, ob, osm, _, _, _, _, _, _, ow, _, _, _, _, _, _ = offsets(n)
    r = prm[P_REST]
    k0 = prm[P_K0]
    for i in range(n):
        dx = y[0] - anc[i, 0]
        dy = y[1] - anc[i, 1]
        li = math.sqrt(dx * dx + dy * dy)
        exi = dx / li
        eyi = dy / li
        ld = exi * y[2] + eyi * y[3]
        length[i] = li
        ldot[i] = ld
        ex[i] = exi
        ey[i] = eyi
        S[2 * i] = math.copysign(math.sqrt(abs(ld) / r), ld) if ld != 0.0 else 0.0  # eq (18), Ia
        S[2 * i + 1] = (li - r) / r  # eq (18), II
    g = prm[P_G]
    for i in range(n):
        acc = 0.0
        row = ow + i * 2 * n
        for p in range(2 * n):
            acc += y[row + p] * S[p]
        alpha[i] = y[ox + i] + g * acc  # eq (17)
        k[i] = k0 + math.tanh(alpha[i])  # eq (16)
        ib = (k[i] / k0) * (length[i] - r) / r
        s[i] = prm[P_IB_GAIN] * ib + prm[P_SPINDLE_GAIN] * (S[2 * i] + S[2 * i + 1])  # eq (4)
        sm = y[osm + i]
        I[i] = (s[i] - sm) * math.exp(y[oa + i]) + sm + y[ob + i]  # eq (5)


@numba.njit(cache=False, error_model="numpy")
def _performance(y, n, centers, heights, sigma2):
    """Eqs (20)-(22): the Gaussian landscape at the held phase differences, times ``valid``."""
    _, _, _, _, _, _, _, _, _, _, _, _, _, _, ophi, ovalid, _, _ = offsets(n)
    total = 0.0
    for q in range(centers.shape[0]):
        d2 = 0.0
        for a in range(n - 1):
            d = abs(y[ophi + a] - centers[q, a])
            d = min(TWO_PI - d, d)
            d2 += d * d
        total += heights[q] * math.exp(-d2 / (2.0 * sigma2))
    return y[ovalid] * total


@numba.njit(cache=False, error_model="numpy")
def work_arrays(n):
    """The arrays :func:`rhs` writes the signals of one system with N muscles into (uninitialised):
    ``length, ldot, ex, ey`` [N], ``S`` [2N], ``alpha, k, s, I`` [N]."""
    return (
        np.empty(n),
        np.empty(n),
        np.empty(n),
        np.empty(n),
        np.empty(2 * n),
        np.empty(n),
        np.empty(n),
        np.empty(n),
        np.empty(n),
    )


@numba.njit(cache=False, error_model="numpy")
def rhs(y, dy, n, prm, anc, perf, length, ldot, ex, ey, S, alpha, k, s, I):  # noqa: E741
    """d(y)/dt of the continuous part of one state row (``perf``: eq 20's P, held over the step)."""
    ox, oy, oa, ob, osm, oim, oiq, omu, oed, oe, oeta, ow, oam, osmean, _, _, _, _ = offsets(n)
    _signals(y, n, prm, anc, length, ldot, ex, ey, S, alpha, k, s, I)
    # mass-spring, eqs (13)-(15)
    fx = 0.0
    fy = 0.0
    r = prm[P_REST]
    c = prm[P_DAMPING]
    for i in range(n):
        f = -k[i] * (length[i] - r) - c * ldot[i]
        fx += f * ex[i]
        fy += f * ey[i]
    dy[0] = y[2]
    dy[1] = y[3]
    dy[2] = fx / prm[P_MASS] + prm[P_FEX]
    dy[3] = fy / prm[P_MASS] + prm[P_FEY]
    # controller, eqs (8)-(10), (23)
    mu = y[omu]
    ed = y[oed]
    e = y[oe]
    z = prm[P_ZMAX] - prm[P_ZRANGE] * mu * (1.0 if mu > prm[P_MU_EPS] else 0.0)
    dy[omu] = (-mu + 1.0 / (1.0 + math.exp(prm[P_G_SLOPE] * e / ed - prm[P_G_OFFSET]))) / prm[P_TAU_MU]
    dy[oed] = (e - ed) / (prm[P_TAU_D_UP] if e > ed else prm[P_TAU_D_DOWN])
    dy[oe] = (perf - e) / prm[P_TAU_E]
    eta = y[oeta]
    dy[oeta] = (-eta + (1.0 if mu < prm[P_MU_EPS] else 0.0)) / prm[P_TAU_ETA]
    # CPGs (eqs 1-3) and SAMs (eqs 5-7)
    tau_h = prm[P_TAU_H]
    cc = prm[P_C]
    sqrt_p = math.sqrt(prm[P_PBVP])
    for i in range(n):
        xx = y[ox + i] + prm[P_XT]
        yy = y[oy + i] + prm[P_YT]
        ii = I[i]
        dy[ox + i] = (cc * (xx - xx * xx * xx / 3.0 - yy + z) + prm[P_DELTA] * (ii - xx)) / prm[P_TAU]
        dy[oy + i] = ((xx - prm[P_B] * yy + prm[P_A]) / cc + prm[P_EPSILON] * ii) / prm[P_TAU]
        im = y[oim + i]
        dev = ii - im
        dy[oa + i] = (sqrt_p - math.sqrt(max(y[oiq + i], 0.0))) / tau_h
        dy[ob + i] = -im / tau_h
        dy[osm + i] = (s[i] - y[osm + i]) / tau_h
        dy[oim + i] = dev / tau_h
        dy[oiq + i] = (dev * dev - y[oiq + i]) / tau_h
    # plasticity, eqs (11)-(12), and the running means of alpha and S
    m2 = 2 * n
    for i in range(n):
        row = ow + i * m2
        err = alpha[i] - y[oam + i]
        for p in range(m2):
            err -= y[row + p] * (S[p] - y[osmean + p])
        for j in range(m2):
            dy[row + j] = eta * err * (S[j] - y[osmean + j])
        dy[oam + i] = (alpha[i] - y[oam + i]) / tau_h
    for p in range(m2):
        dy[osmean + p] = (S[p] - y[osmean + p]) / tau_h


@numba.njit(cache=False, error_model="numpy")
def run(state, params, anchor_points, centers, heights, n_steps, dt):
    """Advance every row of ``state`` ``[B, D]`` by ``n_steps`` classical RK4 steps of ``dt``, in place.

    Args:
        state: ``[B, D]`` float64 (the layout of the module docstring).
        params: the vector of :func:`make_params`.
        anchor_points: ``[N, 2]`` the muscles' anchors (:func:`anchors`); N is taken from it.
        centers: ``[K, N-1]`` the landscape's Gaussian centres; heights ``[K]`` their heights.
        n_steps, dt: the number and size of the steps.

    After each step the phase update: ``theta_j = wrap(atan2(y_j, x_j) + pi)``; when ``theta_1``
    goes from < 0 to >= 0 by less than pi, ``phi_{j-1}`` becomes ``theta_j`` linearly
    interpolated to the crossing, and ``valid`` 1.
    """
    n = anchor_points.shape[0]
    ox, oy, _, _, _, _, _, _, _, _, _, _, _, _, ophi, ovalid, d_c, _ = offsets(n)
    sigma2 = params[P_SIGMA2]
    k1 = np.empty(d_c)
    k2 = np.empty(d_c)
    k3 = np.empty(d_c)
    k4 = np.empty(d_c)
    tmp = np.empty(state.shape[1])
    length, ldot, ex, ey, S, alpha, k, s, I = work_arrays(n)  # noqa: E741
    th0 = np.empty(n)
    th1 = np.empty(n)
    half = 0.5 * dt
    sixth = dt / 6.0
    for b in range(state.shape[0]):
        y = state[b]
        for j in range(n):
            th0[j] = _wrap(math.atan2(y[oy + j], y[ox + j]) + math.pi)
        for q in range(d_c, y.shape[0]):
            tmp[q] = y[q]  # the discrete part, read by the stages
        for _ in range(n_steps):
            perf = _performance(y, n, centers, heights, sigma2)
            rhs(y, k1, n, params, anchor_points, perf, length, ldot, ex, ey, S, alpha, k, s, I)
            for q in range(d_c):
                tmp[q] = y[q] + half * k1[q]
            rhs(tmp, k2, n, params, anchor_points, perf, length, ldot, ex, ey, S, alpha, k, s, I)
            for q in range(d_c):
                tmp[q] = y[q] + half * k2[q]
            rhs(tmp, k3, n, params, anchor_points, perf, length, ldot, ex, ey, S, alpha, k, s, I)
            for q in range(d_c):
                tmp[q] = y[q] + dt * k3[q]
            rhs(tmp, k4, n, params, anchor_points, perf, length, ldot, ex, ey, S, alpha, k, s, I)
            for q in range(d_c):
                y[q] += sixth * (k1[q] + 2.0 * (k2[q] + k3[q]) + k4[q])
            # the discrete phase update
            for j in range(n):
                th1[j] = _wrap(math.atan2(y[oy + j], y[ox + j]) + math.pi)
            if th0[0] < 0.0 and th1[0] >= 0.0 and th1[0] - th0[0] < math.pi:
                f = -th0[0] / (th1[0] - th0[0])
                for j in range(1, n):
                    y[ophi + j - 1] = _wrap(th0[j] + f * _wrap(th1[j] - th0[j]))
                    tmp[ophi + j - 1] = y[ophi + j - 1]
                y[ovalid] = 1.0
                tmp[ovalid] = 1.0
            for j in range(n):
                th0[j] = th1[j]


@numba.njit(cache=False, error_model="numpy")
def _signals_batch(state, params, anchor_points, centers, heights, out):
    """Per row: ``out[b] = (l, ldot, S, alpha, k, ib, s, I, z, P)`` packed (see :func:`signals`)."""
    n = anchor_points.shape[0]
    _, _, _, _, _, _, _, omu, _, _, _, _, _, _, _, _, _, _ = offsets(n)
    length, ldot, ex, ey, S, alpha, k, s, I = work_arrays(n)  # noqa: E741
    r = params[P_REST]
    for b in range(state.shape[0]):
        y = state[b]
        _signals(y, n, params, anchor_points, length, ldot, ex, ey, S, alpha, k, s, I)
        o = out[b]
        o[0:n] = length
        o[n : 2 * n] = ldot
        o[2 * n : 4 * n] = S
        o[4 * n : 5 * n] = alpha
        o[5 * n : 6 * n] = k
        for i in range(n):
            o[6 * n + i] = (k[i] / params[P_K0]) * (length[i] - r) / r
        o[7 * n : 8 * n] = s
        o[8 * n : 9 * n] = I
        mu = y[omu]
        o[9 * n] = params[P_ZMAX] - params[P_ZRANGE] * mu * (1.0 if mu > params[P_MU_EPS] else 0.0)
        o[9 * n + 1] = _performance(y, n, centers, heights, params[P_SIGMA2])


def signals(state, params, anchor_points, centers, heights) -> dict[str, np.ndarray]:
    """The derived signals of every row, by name: ``length``, ``velocity`` (``ldot``), ``Ia``,
    ``II``, ``S`` (interleaved, eq 18), ``alpha``, ``k``, ``ib``, ``s``, ``I`` (each ``[B, N]`` or
    ``[B, 2N]``), ``z`` and ``P`` (``[B]``)."""
    n = anchor_points.shape[0]
    state = np.ascontiguousarray(state, dtype=np.float64).reshape(-1, state.shape[-1])
    out = np.empty((state.shape[0], 9 * n + 2))
    _signals_batch(state, params, anchor_points, centers, heights, out)
    names = ("length", "velocity", "S", "alpha", "k", "ib", "s", "I")
    widths = (n, n, 2 * n, n, n, n, n, n)
    result, at = {}, 0
    for name, w in zip(names, widths, strict=True):
        result[name] = out[:, at : at + w]
        at += w
    result["Ia"], result["II"] = result["S"][:, 0::2], result["S"][:, 1::2]
    result["z"], result["P"] = out[:, 9 * n], out[:, 9 * n + 1]
    return result
