"""The numba reference's parameters (eqs 1-23's constants, :func:`make_params`), the
anchors of the mass-spring's muscles and the flat state's layout (:func:`offsets`, :func:`layout`,
:func:`unpack`); see the package's docstring for the table."""

from __future__ import annotations

import math

import numba
import numpy as np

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


#: the framework's state key (``neurobody.experiments.massspring.massspring_circuit``'s TensorDict)
#: -> the name of the same variable in this layout
FRAMEWORK_NAMES = {
    ("body", "pos"): "pos",
    ("body", "vel"): "vel",
    ("cpg", "x"): "x",
    ("cpg", "y"): "y",
    ("sam", "A"): "A",
    ("sam", "B"): "B",
    ("sam", "s_mean"): "s_mean",
    ("sam", "I_mean"): "I_mean",
    ("sam", "I_msq"): "I_sq",
    ("controller", "mu"): "mu",
    ("controller", "E_d"): "E_d",
    ("performance", "E"): "E",
    ("plasticity", "eta"): "eta",
    ("plasticity", "w"): "W",
    ("plasticity", "target_mean"): "alpha_mean",
    ("plasticity", "afferent_mean"): "S_mean",
    ("phase", "phi"): "phi",
    ("phase", "valid"): "valid",
}


def from_framework(state, n: int) -> np.ndarray:
    """The framework's state (a TensorDict ``[B]`` of the paper's circuit on the mass-spring with
    ``n`` muscles) as rows of this layout ``[B, D]``, through :data:`FRAMEWORK_NAMES`."""
    out = np.zeros((state.batch_size[0], state_size(n)))
    views = unpack(out, n)
    for key, name in FRAMEWORK_NAMES.items():
        views[name][:] = state[key].reshape(views[name].shape).numpy()
    return out
