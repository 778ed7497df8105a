"""A hand-written numba reference of the paper's full closed loop on the N-muscle mass-spring.

Shim & Husbands (2015), sections 3 and 4.1: per muscle ``i`` a CPG (eqs 1-3), a sensor adaptation
module (SAM, eqs 4-7), an alpha motor neuron (eq 17) with plastic afferent weights (eqs 11-12),
spindle afferents (eqs 18-19) and a spring-damper muscle (eqs 13-16); globally the performance
landscape (eqs 20-23) and the bifurcation controller (eqs 8-10). Everything is float64 and
advanced together with the classical RK4 method at a fixed ``dt``; after every step a discrete
update measures the CPG phase differences when CPG 1 crosses its zero phase.

It is written plainly from the equations, independently of the torch blocks, as the baseline the
step-rate benchmarks compare against and as a trajectory to check the block circuit against.

The "working" configuration (the defaults of :func:`make_params`), where it departs from or
completes the paper's print:

* the Golgi term enters the SAM's raw signal with a minus sign, ``s = -S^Ib + 0.6 (S^Ia + S^II)``
  (eq 4 prints ``+S^Ib``; parameter ``ib_gain``);
* ``tau_d = 5T`` while ``E > E_d`` and ``25T`` otherwise (the text's "rate of decrease five-fold
  lower than the rate of increase"; eq 10 prints the opposite assignment);
* eq (6)'s square root of the squared deviation is the root of its running mean ``Iq``;
* the muscles are pre-stretched: anchors at distance 2 for rest length 1 (see
  ``bodies/massspring.py`` for why the literal distance 1 leaves the mass at rest);
* the performance ``P`` is 0 until the first phase measurement (``valid``).

Flat state layout, one row per system (``state`` is ``[B, D]``, ``D = 2 N^2 + 11 N + 8``), all
continuous variables first (the RK4 part, ``D_c = 2 N^2 + 10 N + 8`` entries), then the discrete
ones (changed only by the phase update). With ``o = offsets(N)``:

====================  ==============================  ===========================================
name                  index                           meaning
====================  ==============================  ===========================================
``pos``               ``0, 1``                        mass position (eq 13)
``vel``               ``2, 3``                        mass velocity (eq 14)
``x``                 ``4 .. 4+N``                    centred CPG state ``x_i^cpg`` (eqs 1, 3)
``y``                 ``o.y .. +N``                   centred CPG state ``y_i^cpg`` (eqs 2, 3)
``A``                 ``o.A .. +N``                   SAM gain exponent (eq 6)
``B``                 ``o.B .. +N``                   SAM offset (eq 7)
``s_mean``            ``o.sm .. +N``                  low-passed raw signal ``s`` (eq 5)
``I_mean``            ``o.Im .. +N``                  low-passed ``I(s)`` (eqs 6-7)
``I_sq``              ``o.Iq .. +N``                  low-passed ``(I - I_mean)^2`` (eq 6)
``mu``                ``o.mu``                        bifurcation parameter (eq 9)
``E_d``               ``o.Ed``                        desired performance (eq 10)
``E``                 ``o.E``                         performance (eq 23)
``eta``               ``o.eta``                       learning rate (eq 12)
``W``                 ``o.W .. +2N^2``                afferent weights ``W[i, p]``, row-major
                                                      ``[N, 2N]`` (eqs 11, 17)
``alpha_mean``        ``o.am .. +N``                  low-passed alpha (eq 11)
``S_mean``            ``o.Sm .. +2N``                 low-passed afferents ``S`` (eq 11)
``phi``               ``o.phi .. +N-1``               phase differences of CPGs 2..N to CPG 1
                                                      (discrete, held between updates)
``valid``             ``o.valid``                     1 once a phase measurement exists (discrete)
====================  ==============================  ===========================================

:func:`layout` gives the same table as ``name -> (start, shape)``; :func:`unpack` returns named
``[B, *shape]`` views, :func:`signals` the derived signals (lengths, afferents, alpha, I, ...).
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = [
    "PARAM_NAMES",
    "PAPER_CENTERS",
    "PAPER_HEIGHTS",
    "PERIOD",
    "anchors",
    "initial_state",
    "layout",
    "limit_cycle_point",
    "make_params",
    "offsets",
    "run",
    "signals",
    "state_size",
    "trajectory",
    "unpack",
]

#: The CPG period T the paper's time constants are based on (section 4.1).
PERIOD = 8.1128

#: The parameter vector's entries, in order; :func:`make_params` builds it.
PARAM_NAMES = (
    "mass",  # m, eq (14)
    "k0",  # reference stiffness, eq (16)
    "damping",  # c of eq (15)
    "rest_length",  # r, eqs (15), (18)
    "fe_x",  # external term of eq (14), outside the 1/m as printed
    "fe_y",
    "g",  # afferent gain of the alpha neuron, eq (17)
    "tau",  # CPG time constant, eqs (1)-(2)
    "a",  # eq (2)
    "b",  # eq (2)
    "c",  # eqs (1)-(2)
    "delta",  # input coupling of x, eq (1)
    "epsilon",  # input coupling of y, eq (2)
    "x_T",  # centring offsets, eq (3)
    "y_T",
    "tau_h",  # SAM and running-mean time constant, eqs (5)-(7), (11)
    "p_bvp",  # target mean square of I, eq (6)
    "ib_gain",  # weight of S^Ib in s, eq (4) (working configuration: -1)
    "spindle_gain",  # weight of S^Ia + S^II in s, eq (4)
    "z_max",  # eq (8)
    "z_range",  # eq (8)
    "mu_eps",  # the threshold epsilon of eqs (8), (12)
    "tau_mu",  # eq (9)
    "G_slope",  # G(x) = 1 / (1 + exp(G_slope x - G_offset)), eq (9)
    "G_offset",
    "tau_d_up",  # tau_d while E > E_d, eq (10)
    "tau_d_down",  # tau_d otherwise
    "tau_e",  # eq (23)
    "sigma2",  # variance of the landscape's Gaussians, eq (20)
    "tau_eta",  # eq (12)
)
(
    P_MASS,
    P_K0,
    P_DAMPING,
    P_REST,
    P_FEX,
    P_FEY,
    P_G,
    P_TAU,
    P_A,
    P_B,
    P_C,
    P_DELTA,
    P_EPSILON,
    P_XT,
    P_YT,
    P_TAU_H,
    P_PBVP,
    P_IB_GAIN,
    P_SPINDLE_GAIN,
    P_ZMAX,
    P_ZRANGE,
    P_MU_EPS,
    P_TAU_MU,
    P_G_SLOPE,
    P_G_OFFSET,
    P_TAU_D_UP,
    P_TAU_D_DOWN,
    P_TAU_E,
    P_SIGMA2,
    P_TAU_ETA,
) = range(len(PARAM_NAMES))

_DEFAULTS = {
    "mass": 1.0,
    "k0": 1.0,
    "damping": 2.0,
    "rest_length": 1.0,
    "fe_x": 0.0,
    "fe_y": 0.0,
    "g": 0.1,
    "tau": 1.0,
    "a": 0.7,
    "b": 0.675,
    "c": 1.75,
    "delta": 0.013,
    "epsilon": 0.022,
    "x_T": -0.21387,
    "y_T": 0.72019,
    "tau_h": 5 * PERIOD,
    "p_bvp": 1.3932,
    "ib_gain": -1.0,
    "spindle_gain": 0.6,
    "z_max": 0.73,
    "z_range": 0.32,
    "mu_eps": 0.001,
    "tau_mu": PERIOD,
    "G_slope": 16.0,
    "G_offset": 8.0,
    "tau_d_up": 5 * PERIOD,
    "tau_d_down": 25 * PERIOD,
    "tau_e": 5 * PERIOD,
    "sigma2": 0.4,
    "tau_eta": PERIOD,
}

#: Figure 5's Gaussian centres A, B, C, D on the (phi_12, phi_13) torus, ``[K, N-1]`` for N = 3.
PAPER_CENTERS = np.array([[-1.4, -1.3], [-1.9, 1.5], [1.5, -1.9], [1.8, 1.8]])
#: Their heights (eq 20's m_i).
PAPER_HEIGHTS = np.array([1.0, 0.8, 0.6, 0.4])

TWO_PI = 2.0 * math.pi


def make_params(**overrides: float) -> np.ndarray:
    """The parameter vector (float64, ordered as :data:`PARAM_NAMES`), the defaults overridden."""
    unknown = set(overrides) - set(PARAM_NAMES)
    if unknown:
        raise ValueError(f"unknown parameter(s) {sorted(unknown)}; known: {', '.join(PARAM_NAMES)}")
    values = _DEFAULTS | overrides
    return np.array([float(values[name]) for name in PARAM_NAMES])


def anchors(n: int, anchor_distance: float = 2.0, anchor_angle: float = math.pi / 2) -> np.ndarray:
    """The muscles' anchor points ``[N, 2]``: ``anchor_distance (cos a_i, sin a_i)`` with
    ``a_i = anchor_angle + 2 pi i / N`` (as in ``bodies.MassSpring``)."""
    angle = anchor_angle + TWO_PI * np.arange(n) / n
    return anchor_distance * np.stack((np.cos(angle), np.sin(angle)), axis=1)


# -- layout -------------------------------------------------------------------------------------


@numba.njit(cache=False, error_model="numpy")
def offsets(n):
    """The start index of each variable for N muscles (see the module docstring), as a tuple
    ``(x, y, A, B, sm, Im, Iq, mu, Ed, E, eta, W, am, Sm, phi, valid, D_c, D)``."""
    x = 4
    y = x + n
    a = y + n
    b = a + n
    sm = b + n
    im = sm + n
    iq = im + n
    mu = iq + n
    ed = mu + 1
    e = ed + 1
    eta = e + 1
    w = eta + 1
    am = w + 2 * n * n
    smean = am + n
    d_c = smean + 2 * n
    phi = d_c
    valid = phi + n - 1
    return x, y, a, b, sm, im, iq, mu, ed, e, eta, w, am, smean, phi, valid, d_c, valid + 1


def state_size(n: int) -> int:
    """``D`` for N muscles."""
    return offsets.py_func(n)[-1]


def layout(n: int) -> dict[str, tuple[int, tuple[int, ...]]]:
    """``name -> (start, shape)`` of every variable in a state row for N muscles."""
    x, y, a, b, sm, im, iq, mu, ed, e, eta, w, am, smean, phi, valid, _, _ = offsets.py_func(n)
    return {
        "pos": (0, (2,)),
        "vel": (2, (2,)),
        "x": (x, (n,)),
        "y": (y, (n,)),
        "A": (a, (n,)),
        "B": (b, (n,)),
        "s_mean": (sm, (n,)),
        "I_mean": (im, (n,)),
        "I_sq": (iq, (n,)),
        "mu": (mu, (1,)),
        "E_d": (ed, (1,)),
        "E": (e, (1,)),
        "eta": (eta, (1,)),
        "W": (w, (n, 2 * n)),
        "alpha_mean": (am, (n,)),
        "S_mean": (smean, (2 * n,)),
        "phi": (phi, (n - 1,)),
        "valid": (valid, (1,)),
    }


def unpack(state: np.ndarray, n: int) -> dict[str, np.ndarray]:
    """Named views ``[B, *shape]`` into ``state`` ``[B, D]`` (no copy)."""
    batch = state.shape[0]
    return {
        name: state[:, start : start + math.prod(shape)].reshape(batch, *shape)
        for name, (start, shape) in layout(n).items()
    }


# -- the equations ------------------------------------------------------------------------------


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
def _rhs(y, dy, n, prm, anc, perf, length, ldot, ex, ey, S, alpha, k, s, I):  # noqa: E741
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
    length = np.empty(n)
    ldot = np.empty(n)
    ex = np.empty(n)
    ey = np.empty(n)
    S = np.empty(2 * n)
    alpha = np.empty(n)
    k = np.empty(n)
    s = np.empty(n)
    I = np.empty(n)  # noqa: E741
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
            _rhs(y, k1, n, params, anchor_points, perf, length, ldot, ex, ey, S, alpha, k, s, I)
            for q in range(d_c):
                tmp[q] = y[q] + half * k1[q]
            _rhs(tmp, k2, n, params, anchor_points, perf, length, ldot, ex, ey, S, alpha, k, s, I)
            for q in range(d_c):
                tmp[q] = y[q] + half * k2[q]
            _rhs(tmp, k3, n, params, anchor_points, perf, length, ldot, ex, ey, S, alpha, k, s, I)
            for q in range(d_c):
                tmp[q] = y[q] + dt * k3[q]
            _rhs(tmp, k4, n, params, anchor_points, perf, length, ldot, ex, ey, S, alpha, k, s, I)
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
    length = np.empty(n)
    ldot = np.empty(n)
    ex = np.empty(n)
    ey = np.empty(n)
    S = np.empty(2 * n)
    alpha = np.empty(n)
    k = np.empty(n)
    s = np.empty(n)
    I = np.empty(n)  # noqa: E741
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


# -- initial state ------------------------------------------------------------------------------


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


if __name__ == "__main__":
    for batch, steps in ((1, 200_000), (256, 2_000)):
        print(f"B = {batch:4d}: {benchmark(batch, steps):,.0f} system-steps/s (N = 3, dt = 1e-3, RK4, one thread)")
