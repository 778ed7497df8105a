"""The paper's circuit against the tools a researcher would pick instead: JAX, diffrax and Brian2.

The system is the one of ``benchmarks/numba_paper.py`` (Shim & Husbands 2015, sections 3 and
4.1, the working configuration, learning on): per muscle a CPG (eqs 1-3), a SAM (eqs 4-7), an
alpha motor neuron (eq 17) with plastic afferent weights (eqs 11-12), spindle afferents (eqs
18-19) and a spring-damper muscle on the point mass (eqs 13-16); the performance landscape (eqs
20-23) and the bifurcation controller (eqs 8-10). Classical RK4, dt = 0.01, float64, and after
every step the discrete phase update at CPG 1's zero crossing (``numba_paper.run``). Each peer
is written here from those flattened equations, in the numba loop's flat state layout:

- ``jax``: a ``jax.jit`` of a ``lax.fori_loop`` of RK4 steps of one system, ``jax.vmap``-ed over
  systems (x64 on, XLA on one thread);
- ``diffrax``: the same loop with diffrax's explicit Runge-Kutta solver under the classical RK4
  tableau (diffrax ships none), one ``solver.step`` per step: the phase update between steps
  changes the state, which ``diffeqsolve`` has no place for;
- ``brian2``: one ``NeuronGroup`` whose neurons are the systems, each with the 2N^2 + 10N + 8 ODE
  variables, stepped by the four RK4 stages written out as Brian2 statements (the default,
  ``--brian2-method stages``) or by Brian2's ``rk4`` state updater on the equations (``rk4``:
  minutes of sympy to generate), the phase update after each step, in C++ standalone mode (the
  body's ODEs are ordinary equations of the group, so standalone expresses the coupling): one
  build per batch size and run length, the binary's run timed on the wall, compiled with
  Brian2's default flags (``-O3 -ffast-math -march=native``);
- ``brian2-ieee``: the same compiled with the fused step's flags (``neurobody.fused.build.CXXFLAGS``:
  no fast-math, no contraction into fused multiply-adds), which keep results reproducible.

Beside them, measured in the same run: the fused step (``Simulator(stepping="fused")``, the
recipes' default, compiled cold into an empty cache) and the hand-written numba loop. Everything
on one thread. For each batch: system-steps per second (best over ``--rounds`` rounds; the ratio
to the fused step is the median of the per-round ratios, so that a shared machine's changing
load hits all alike), each peer's compile time (the fused step's and brian2's build include the
C++ compiler), and its agreement with the fused step after 1000 steps from the same state: the
largest ``|peer - fused| / max(|fused|, 1)`` over every state entry (goal 1e-9). A peer that is
not installed is skipped with a line saying so (``pip install -c constraints.txt -e ".[peers]"``).

    python -m benchmarks.bench_peers                          # batch 1, 8, 256, 4096
    python -m benchmarks.bench_peers --batches 8 --peers jax,brian2 --rounds 1
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import re
import statistics
import subprocess
import tempfile
import time

import numpy as np
import torch

from benchmarks import numba_paper as ref
from benchmarks.results import save_results
from neurobody import Simulator
from neurobody.architectures import PaperConfig
from neurobody.experiments.massspring import massspring_circuit
from neurobody.fused.build import CXXFLAGS

DT = 0.01
N = 3
AGREE_STEPS = 1000
GOAL_AGREEMENT = 1e-9
PEERS = ("numba", "jax", "diffrax", "brian2", "brian2-ieee")
#: the Python package each peer needs
REQUIRES = {"numba": "numba", "jax": "jax", "diffrax": "diffrax", "brian2": "brian2", "brian2-ieee": "brian2"}


def phases(batch: int) -> torch.Tensor:
    """The initial CPG angle-phases ``[B, 3]``: CPG 1 at 0, the others spread over (-3, 3)."""
    out = torch.zeros(batch, N, dtype=torch.float64)
    out[:, 1:] = torch.linspace(-3, 3, 2 * batch, dtype=torch.float64).reshape(batch, 2)
    return out


def gap(peer: np.ndarray, fused: np.ndarray) -> float:
    """``max |peer - fused| / max(|fused|, 1)`` over every entry (NaN counts as infinite)."""
    g = np.abs(peer - fused) / np.maximum(np.abs(fused), 1.0)
    return math.inf if np.isnan(g).any() else float(g.max())


class Fused:
    """The framework's fused step on the paper's circuit."""

    def __init__(self, batch: int, steps: int) -> None:
        circuit = massspring_circuit(PaperConfig(dt=DT), initial_phase=phases(batch))
        self.state0 = circuit.initial_state(batch)
        self.batch = batch
        agree = Simulator(circuit, DT, every=AGREE_STEPS, chunk=AGREE_STEPS, stepping="fused", progress=False)
        times = []
        for _ in range(2):  # the first call compiles (cold), the second only steps
            start = time.perf_counter()
            self.agreed = agree.run(self.state0, AGREE_STEPS * DT)
            times.append(time.perf_counter() - start)
        self.compile_s = times[0] - times[1]
        self.sim = Simulator(circuit, DT, every=steps, chunk=steps, stepping="fused", progress=False)
        self.run, self.steps = self.agreed, steps
        self.rate()  # the timing simulator's first call (its chunk length's first)

    def rate(self) -> float:
        start = time.perf_counter()
        self.run = self.sim.run(self.run.state, self.steps * DT, t0=self.run.t)
        return self.batch * self.steps / (time.perf_counter() - start)


class Numba:
    """The hand-written numba loop (``benchmarks/numba_paper.py``)."""

    def __init__(self, state0: np.ndarray, steps: int) -> None:
        self.args = (ref.make_params(), ref.anchors(N), ref.PAPER_CENTERS, ref.PAPER_HEIGHTS)
        self.state, self.steps = state0.copy(), steps
        start = time.perf_counter()
        ref.run(self.state[:1].copy(), *self.args, 1, DT)
        self.compile_s = time.perf_counter() - start  # 0 once compiled earlier in this process
        ref.run(self.state, *self.args, AGREE_STEPS, DT)
        self.agreed = self.state.copy()

    def rate(self) -> float:
        start = time.perf_counter()
        ref.run(self.state, *self.args, self.steps, DT)
        return len(self.state) * self.steps / (time.perf_counter() - start)


# -- JAX and diffrax ----------------------------------------------------------------------------


def jax_runner(solver: str):
    """``run(state [B, D], n_steps) -> state``, jitted: a ``fori_loop`` of RK4 steps of one
    system (the classical stages written out, or diffrax's ERK with the classical tableau),
    ``vmap``-ed over the rows."""
    flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_multi_thread_eigen" not in flags:  # read when jax starts its CPU backend
        os.environ["XLA_FLAGS"] = flags + " --xla_cpu_multi_thread_eigen=false"
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    ox, oy, oa, ob, osm, oim, oiq, omu, oed, oe, oeta, ow, oam, osmean, ophi, ovalid, d_c, _ = ref.offsets.py_func(N)
    p = dict(zip(ref.PARAM_NAMES, ref.make_params().tolist(), strict=True))
    anc = ref.anchors(N)
    centers, heights = ref.PAPER_CENTERS, ref.PAPER_HEIGHTS
    r, two_pi, m2 = p["rest_length"], ref.TWO_PI, 2 * N

    def wrap(a):
        return a - two_pi * jnp.floor((a + math.pi) / two_pi)

    def performance(disc):
        """Eqs (20)-(22) at the held phase differences, times ``valid``."""
        total = 0.0
        for q in range(len(heights)):
            d2 = 0.0
            for a in range(N - 1):
                d = jnp.abs(disc[a] - centers[q, a])
                d = jnp.minimum(two_pi - d, d)
                d2 = d2 + d * d
            total = total + heights[q] * jnp.exp(-d2 / (2.0 * p["sigma2"]))
        return disc[N - 1] * total

    def rhs(y, perf):
        """d/dt of the continuous part ``y`` [D_c] of one system (``numba_paper.rhs``)."""
        dx, dyy = y[0] - anc[:, 0], y[1] - anc[:, 1]
        length = jnp.sqrt(dx * dx + dyy * dyy)
        ex, ey = dx / length, dyy / length
        ldot = ex * y[2] + ey * y[3]
        ia = jnp.where(ldot != 0.0, jnp.copysign(jnp.sqrt(jnp.abs(ldot) / r), ldot), 0.0)  # eq (18)
        s = jnp.stack((ia, (length - r) / r), axis=1).reshape(m2)  # S, interleaved Ia, II
        w = y[ow : ow + N * m2].reshape(N, m2)
        acc = 0.0
        for q in range(m2):
            acc = acc + w[:, q] * s[q]
        alpha = y[ox : ox + N] + p["g"] * acc  # eq (17)
        k = p["k0"] + jnp.tanh(alpha)  # eq (16)
        raw = p["ib_gain"] * ((k / p["k0"]) * (length - r) / r) + p["spindle_gain"] * (s[0::2] + s[1::2])  # eq (4)
        sm = y[osm : osm + N]
        i_sam = (raw - sm) * jnp.exp(y[oa : oa + N]) + sm + y[ob : ob + N]  # eq (5)
        f = -k * (length - r) - p["damping"] * ldot  # eqs (13)-(15)
        fx, fy = 0.0, 0.0
        for i in range(N):
            fx, fy = fx + f[i] * ex[i], fy + f[i] * ey[i]
        mu, ed, e, eta = y[omu], y[oed], y[oe], y[oeta]
        z = p["z_max"] - p["z_range"] * mu * jnp.where(mu > p["mu_eps"], 1.0, 0.0)  # eq (8)
        d_mu = (-mu + 1.0 / (1.0 + jnp.exp(p["G_slope"] * e / ed - p["G_offset"]))) / p["tau_mu"]  # eq (9)
        d_ed = (e - ed) / jnp.where(e > ed, p["tau_d_up"], p["tau_d_down"])  # eq (10)
        d_e = (perf - e) / p["tau_e"]  # eq (23)
        d_eta = (-eta + jnp.where(mu < p["mu_eps"], 1.0, 0.0)) / p["tau_eta"]  # eq (12)
        xx, yy = y[ox : ox + N] + p["x_T"], y[oy : oy + N] + p["y_T"]  # eq (3)
        cc, tau_h = p["c"], p["tau_h"]
        d_x = (cc * (xx - xx * xx * xx / 3.0 - yy + z) + p["delta"] * (i_sam - xx)) / p["tau"]  # eq (1)
        d_y = ((xx - p["b"] * yy + p["a"]) / cc + p["epsilon"] * i_sam) / p["tau"]  # eq (2)
        im, iq = y[oim : oim + N], y[oiq : oiq + N]
        dev = i_sam - im
        d_a = (math.sqrt(p["p_bvp"]) - jnp.sqrt(jnp.maximum(iq, 0.0))) / tau_h  # eq (6)
        am, smean = y[oam : oam + N], y[osmean : osmean + m2]
        err = alpha - am
        for q in range(m2):
            err = err - w[:, q] * (s[q] - smean[q])
        d_w = eta * err[:, None] * (s - smean)[None, :]  # eq (11)
        parts = (y[2:4], jnp.stack((fx / p["mass"] + p["fe_x"], fy / p["mass"] + p["fe_y"])), d_x, d_y, d_a)
        parts += (-im / tau_h, (raw - sm) / tau_h, dev / tau_h, (dev * dev - iq) / tau_h)  # eqs (5)-(7)
        parts += (jnp.stack((d_mu, d_ed, d_e, d_eta)), d_w.reshape(-1), (alpha - am) / tau_h, (s - smean) / tau_h)
        return jnp.concatenate(parts)

    half, sixth = 0.5 * DT, DT / 6.0
    if solver == "diffrax":
        import diffrax

        class RK4(diffrax.AbstractERK):
            """The classical 4-stage Runge-Kutta method (no embedded error estimate)."""

            tableau = diffrax.ButcherTableau(
                c=np.array([0.5, 0.5, 1.0]),
                b_sol=np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6]),
                b_error=np.zeros(4),
                a_lower=(np.array([0.5]), np.array([0.0, 0.5]), np.array([0.0, 0.0, 1.0])),
            )
            interpolation_cls = diffrax.ThirdOrderHermitePolynomialInterpolation.from_k

            def order(self, terms):
                return 4

        term, rk4 = diffrax.ODETerm(lambda t, y, perf: rhs(y, perf)), RK4()

        def advance(y, perf):  # the system is autonomous: every step from t = 0 to dt
            return rk4.step(term, 0.0, DT, y, perf, None, made_jump=False)[0]
    else:

        def advance(y, perf):
            k1 = rhs(y, perf)
            k2 = rhs(y + half * k1, perf)
            k3 = rhs(y + half * k2, perf)
            k4 = rhs(y + DT * k3, perf)
            return y + sixth * (k1 + 2.0 * (k2 + k3) + k4)

    def angles(y):
        return wrap(jnp.arctan2(y[oy : oy + N], y[ox : ox + N]) + math.pi)

    def step(_, carry):
        """One RK4 step, then the phase update when CPG 1 crosses its zero phase."""
        y, disc, th0 = carry
        y = advance(y, performance(disc))
        th1 = angles(y)
        cross = (th0[0] < 0.0) & (th1[0] >= 0.0) & (th1[0] - th0[0] < math.pi)
        f = -th0[0] / (th1[0] - th0[0])
        phi = jnp.where(cross, wrap(th0[1:] + f * wrap(th1[1:] - th0[1:])), disc[: N - 1])
        return y, jnp.concatenate((phi, jnp.where(cross, 1.0, disc[N - 1 :]))), th1

    def run_one(row, n_steps):
        y, disc, _ = jax.lax.fori_loop(0, n_steps, step, (row[:d_c], row[d_c:], angles(row)))
        return jnp.concatenate((y, disc))

    assert (ophi, ovalid) == (d_c, d_c + N - 1)
    return jax, jax.jit(jax.vmap(run_one, in_axes=(0, None)))


class Jax:
    """A peer written in JAX (``solver``: ``"jax"`` or ``"diffrax"``)."""

    def __init__(self, state0: np.ndarray, steps: int, solver: str) -> None:
        self.jax, run = jax_runner(solver)
        x = self.jax.numpy.asarray(state0)
        start = time.perf_counter()
        self.run = run.lower(x, AGREE_STEPS).compile()
        self.compile_s = time.perf_counter() - start
        self.state = self.run(x, AGREE_STEPS).block_until_ready()
        self.agreed, self.steps = np.asarray(self.state), steps

    def rate(self) -> float:
        start = time.perf_counter()
        self.state = self.run(self.state, self.steps).block_until_ready()
        return self.state.shape[0] * self.steps / (time.perf_counter() - start)


# -- Brian2 -------------------------------------------------------------------------------------


def import_brian2():
    """``brian2``, importable beside numpy >= 2.4: brian2 2.9.0, the last release for Python 3.11,
    reads ``numpy.ndarray.ptp`` when it is imported, a method numpy 2.4 removed; the function
    ``numpy.ptp`` stands in for it."""
    if not hasattr(np.ndarray, "ptp"):
        import ctypes
        import gc

        gc.get_referents(np.ndarray.__dict__)[0]["ptp"] = lambda a, *args, **kw: np.ptp(a, *args, **kw)
        ctypes.pythonapi.PyType_Modified(ctypes.py_object(np.ndarray))
    import brian2

    return brian2


def brian2_model(n: int = N) -> tuple[list, list, list, list, dict]:
    """One system as Brian2 expressions (``numba_paper.rhs``, all dimensionless, time in
    seconds): ``(subexpressions, derivatives, parameters, phase_update, namespace)``, the
    subexpressions ``(name, expr)`` in an order that evaluates each after what it reads, the
    derivatives ``(variable, expr)``, the discrete variables, the phase update after each step as
    abstract code, and the constants. Variables are named as the flat layout's entries (``W_i_p``:
    ``W[i, p]``), ``th_j`` CPG j's angle-phase after the last step."""
    m2, k = 2 * n, len(ref.PAPER_HEIGHTS)
    sub = []
    for i in range(n):  # muscle geometry (eq 15) and afferents (eq 18)
        sub += [(f"gx_{i}", f"pos_0 - ax_{i}"), (f"gy_{i}", f"pos_1 - ay_{i}")]
        sub += [(f"l_{i}", f"sqrt(gx_{i} * gx_{i} + gy_{i} * gy_{i})")]
        sub += [(f"ex_{i}", f"gx_{i} / l_{i}"), (f"ey_{i}", f"gy_{i} / l_{i}")]
        sub += [(f"ld_{i}", f"ex_{i} * vel_0 + ey_{i} * vel_1")]
        sub += [(f"S_{2 * i}", f"sign(ld_{i}) * sqrt(abs(ld_{i}) / r)"), (f"S_{2 * i + 1}", f"(l_{i} - r) / r")]
    for i in range(n):
        sub += [
            (f"alpha_{i}", f"x_{i} + g * ({' + '.join(f'W_{i}_{q} * S_{q}' for q in range(m2))})"),  # eq (17)
            (f"k_{i}", f"k0 + tanh(alpha_{i})"),  # eq (16)
            (f"s_{i}", f"ib_gain * ((k_{i} / k0) * (l_{i} - r) / r) + spindle_gain * (S_{2 * i} + S_{2 * i + 1})"),
            (f"I_{i}", f"(s_{i} - sm_{i}) * exp(A_{i}) + sm_{i} + B_{i}"),  # eq (5)
            (f"f_{i}", f"-k_{i} * (l_{i} - r) - damping * ld_{i}"),  # eq (15)
            (f"xx_{i}", f"x_{i} + x_T"),  # eq (3)
            (f"yy_{i}", f"y_{i} + y_T"),
            (f"err_{i}", f"alpha_{i} - am_{i} - ({' + '.join(f'W_{i}_{q} * (S_{q} - Sm_{q})' for q in range(m2))})"),
        ]
    sub.append(("z", "z_max - z_range * mu * int(mu > mu_eps)"))  # eq (8)
    for q in range(k):  # eqs (20)-(22): torus distances to each centre
        for a in range(n - 1):
            sub.append((f"d_{q}_{a}", f"clip(abs(phi_{a} - c_{q}_{a}), -inf, two_pi - abs(phi_{a} - c_{q}_{a}))"))
    gauss = [
        f"h_{q} * exp(-({' + '.join(f'd_{q}_{a} * d_{q}_{a}' for a in range(n - 1))}) / (2.0 * sigma2))"
        for q in range(k)
    ]
    sub.append(("P", f"valid * ({' + '.join(gauss)})"))
    fx, fy = (" + ".join(f"f_{i} * e{c}_{i}" for i in range(n)) for c in "xy")
    der = [("pos_0", "vel_0"), ("pos_1", "vel_1")]
    der += [("vel_0", f"({fx}) / mass + fe_x"), ("vel_1", f"({fy}) / mass + fe_y")]  # eqs (13)-(14)
    for i in range(n):
        der += [
            (
                f"x_{i}",
                f"(c * (xx_{i} - xx_{i} * xx_{i} * xx_{i} / 3.0 - yy_{i} + z) + delta * (I_{i} - xx_{i})) / tau",
            ),
            (f"y_{i}", f"((xx_{i} - b * yy_{i} + a) / c + epsilon * I_{i}) / tau"),  # eqs (1)-(2)
            (f"A_{i}", f"(sqrt_p - sqrt(clip(Iq_{i}, 0, inf))) / tau_h"),  # eq (6)
            (f"B_{i}", f"-Im_{i} / tau_h"),  # eq (7)
            (f"sm_{i}", f"(s_{i} - sm_{i}) / tau_h"),
            (f"Im_{i}", f"(I_{i} - Im_{i}) / tau_h"),
            (f"Iq_{i}", f"((I_{i} - Im_{i}) * (I_{i} - Im_{i}) - Iq_{i}) / tau_h"),
            (f"am_{i}", f"(alpha_{i} - am_{i}) / tau_h"),
        ]
        der += [(f"W_{i}_{q}", f"eta * err_{i} * (S_{q} - Sm_{q})") for q in range(m2)]  # eq (11)
    der += [(f"Sm_{q}", f"(S_{q} - Sm_{q}) / tau_h") for q in range(m2)]
    der += [
        ("mu", "(-mu + 1.0 / (1.0 + exp(G_slope * E / Ed - G_offset))) / tau_mu"),  # eq (9)
        ("Ed", "(E - Ed) / (int(E > Ed) * tau_d_up + int(E <= Ed) * tau_d_down)"),  # eq (10)
        ("E", "(P - E) / tau_e"),  # eq (23)
        ("eta", "(-eta + int(mu < mu_eps)) / tau_eta"),  # eq (12)
    ]
    params = ["valid"] + [f"phi_{a}" for a in range(n - 1)] + [f"th_{j}" for j in range(n)]
    # the phase update (numba_paper.run); selections by 0/1 factors are exact
    code = []
    for j in range(n):
        code += [f"at_{j} = arctan2(y_{j}, x_{j}) + pi", f"th1_{j} = at_{j} - two_pi * floor((at_{j} + pi) / two_pi)"]
    code += [
        "cross = int(th_0 < 0 and th1_0 >= 0 and th1_0 - th_0 < pi)",
        "frac = -th_0 / (cross * (th1_0 - th_0) + (1 - cross))",
    ]
    for j in range(1, n):
        code += [
            f"dth_{j} = th1_{j} - th_{j} - two_pi * floor((th1_{j} - th_{j} + pi) / two_pi)",
            f"to_{j} = th_{j} + frac * dth_{j}",
            f"phi_{j - 1} = cross * (to_{j} - two_pi * floor((to_{j} + pi) / two_pi)) + (1 - cross) * phi_{j - 1}",
        ]
    code += ["valid = cross + (1 - cross) * valid"] + [f"th_{j} = th1_{j}" for j in range(n)]
    namespace = dict(zip(ref.PARAM_NAMES, ref.make_params().tolist(), strict=True))
    namespace |= {"r": namespace["rest_length"], "two_pi": ref.TWO_PI, "sqrt_p": math.sqrt(namespace["p_bvp"])}
    for i, (ax, ay) in enumerate(ref.anchors(n).tolist()):
        namespace |= {f"ax_{i}": ax, f"ay_{i}": ay}
    for q, (height, centre) in enumerate(zip(ref.PAPER_HEIGHTS.tolist(), ref.PAPER_CENTERS.tolist(), strict=True)):
        namespace[f"h_{q}"] = height
        namespace |= {f"c_{q}_{a}": v for a, v in enumerate(centre)}
    return sub, der, params, code, namespace


def brian2_equations(method: str) -> tuple[str, str, dict]:
    """The group's equations, the abstract code it runs after each step, and its namespace.

    ``method="rk4"``: the model's ODEs and subexpressions, integrated by Brian2's ``rk4`` state
    updater, the code the phase update. ``method="stages"``: every variable a parameter, the code
    the four classical RK4 stages written out as statements (each stage's subexpressions and
    derivatives at its point, ``numba_paper.run``'s arithmetic), then the phase update: Brian2's
    ``rk4`` derives its statements by sympy substitution into the fully inlined right-hand sides,
    which takes minutes for these 2N^2 + 10N + 8 coupled ODEs."""
    sub, der, params, phase, namespace = brian2_model()
    if method == "rk4":
        eqs = [f"d{v}/dt = ({e}) / second : 1" for v, e in der] + [f"{u} = {e} : 1" for u, e in sub]
        return "\n".join(eqs + [f"{v} : 1" for v in params]), "\n".join(phase), namespace
    names = [v for v, _ in der] + [u for u, _ in sub]
    pattern = re.compile(r"\b(" + "|".join(sorted(names, key=len, reverse=True)) + r")\b")
    code = []
    for stage, h in enumerate((None, "half", "half", "dt_step"), start=1):
        if h is not None:
            code += [f"{v}__{stage} = {v} + {h} * k{stage - 1}_{v}" for v, _ in der]
        at = (lambda e: e) if h is None else (lambda e, st=stage: pattern.sub(rf"\1__{st}", e))
        code += [f"{at(u)} = {at(e)}" for u, e in sub] + [f"k{stage}_{v} = {at(e)}" for v, e in der]
    code += [f"{v} = {v} + sixth * (k1_{v} + 2.0 * (k2_{v} + k3_{v}) + k4_{v})" for v, _ in der]
    namespace |= {"half": 0.5 * DT, "dt_step": DT, "sixth": DT / 6.0}
    return "\n".join(f"{v} : 1" for v in [v for v, _ in der] + params), "\n".join(code + phase), namespace


def brian2_group(b2, state0: np.ndarray, n_steps: int, method: str = "stages"):
    """A ``NeuronGroup`` of the systems in ``state0`` ``[B, D]`` (flat layout) stepped as
    :func:`brian2_equations` ``(method)`` says, and a ``StateMonitor`` of every state entry each
    1000 steps (or each ``n_steps``, if fewer)."""

    @b2.implementation("cpp", "double arctan2(double y, double x) { return atan2(y, x); }")
    @b2.check_units(y=1, x=1, result=1)
    def arctan2(y, x):
        return np.arctan2(y, x)

    b2.defaultclock.dt = DT * b2.second
    eqs, code, namespace = brian2_equations(method)
    kw = {"method": "rk4"} if method == "rk4" else {}
    group = b2.NeuronGroup(len(state0), eqs, namespace=namespace | {"arctan2": arctan2}, **kw)
    group.run_regularly(code, when="end")  # after the state updater (rk4), as numba_paper.run
    values = ref.unpack(state0, N)
    for name, (var, col) in brian2_names().items():
        setattr(group, name, values[var].reshape(len(state0), -1)[:, col])
    theta = np.arctan2(values["y"], values["x"]) + np.pi
    for j in range(N):
        setattr(group, f"th_{j}", theta[:, j] - ref.TWO_PI * np.floor((theta[:, j] + np.pi) / ref.TWO_PI))
    names = list(brian2_names())
    return group, b2.StateMonitor(group, names, record=True, dt=min(AGREE_STEPS, n_steps) * DT * b2.second)


def brian2_state(source, state0: np.ndarray, sample: int | None = None) -> np.ndarray:
    """The flat state of a Brian2 group (``sample=None``) or of a monitor's ``sample``."""
    out = state0.copy()
    views = ref.unpack(out, N)
    for name, (var, col) in brian2_names().items():
        value = getattr(source, name)
        views[var].reshape(len(out), -1)[:, col] = value[:] if sample is None else value[:, sample]
    return out


class Brian2:
    """The circuit as a Brian2 C++ standalone project, built for this batch size and run length
    (``method``: see :func:`brian2_equations`)."""

    def __init__(self, state0: np.ndarray, steps: int, method: str, ieee: bool) -> None:
        b2 = import_brian2()
        directory = tempfile.mkdtemp(prefix="bench_peers_brian2_")
        b2.set_device("cpp_standalone", directory=directory, build_on_run=False)
        b2.device.reinit()
        b2.device.activate(directory=directory, build_on_run=False)
        b2.prefs.reset_to_defaults()
        b2.prefs.devices.cpp_standalone.extra_make_args_unix = ["-j1"]  # one core, as everything here
        if ieee:
            b2.prefs.codegen.cpp.extra_compile_args_gcc = ["-w", "-std=c++11", *CXXFLAGS]
        start = time.perf_counter()
        self.group, self.monitor = brian2_group(b2, state0, steps, method)
        self.steps = max(steps, AGREE_STEPS)
        b2.Network(self.group, self.monitor).run(self.steps * DT * b2.second)  # generates the code
        b2.device.build(directory=directory, run=False)
        self.compile_s = time.perf_counter() - start
        self.batch, self.directory, self.results = len(state0), directory, b2.device.results_dir
        b2.device.run()  # the first run, read now: the next build resets the device
        self.agreed = (
            brian2_state(self.group, state0) if self.steps == AGREE_STEPS else brian2_state(self.monitor, state0, 1)
        )

    def rate(self) -> float:
        """A run of the built binary, wall time (its own clock counts CPU time, which a loaded
        machine's waits leave out; the wall time includes the binary's start and its writing of
        the results)."""
        start = time.perf_counter()
        subprocess.run(["./main", "--results_dir", self.results], cwd=self.directory, check=True)
        return self.batch * self.steps / (time.perf_counter() - start)


def brian2_names() -> dict[str, tuple[str, int]]:
    """Brian2 variable -> (flat layout name, column within it)."""
    out = {"pos_0": ("pos", 0), "pos_1": ("pos", 1), "vel_0": ("vel", 0), "vel_1": ("vel", 1)}
    for var, short in (("x", "x"), ("y", "y"), ("A", "A"), ("B", "B"), ("s_mean", "sm"), ("I_mean", "Im")):
        out |= {f"{short}_{i}": (var, i) for i in range(N)}
    out |= {f"Iq_{i}": ("I_sq", i) for i in range(N)} | {f"am_{i}": ("alpha_mean", i) for i in range(N)}
    out |= {"mu": ("mu", 0), "Ed": ("E_d", 0), "E": ("E", 0), "eta": ("eta", 0), "valid": ("valid", 0)}
    out |= {f"W_{i}_{q}": ("W", i * 2 * N + q) for i in range(N) for q in range(2 * N)}
    out |= {f"Sm_{q}": ("S_mean", q) for q in range(2 * N)} | {f"phi_{a}": ("phi", a) for a in range(N - 1)}
    return out


def make_peer(name: str, state0: np.ndarray, steps: int, brian2_method: str):
    if name == "numba":
        return Numba(state0, steps)
    if name in ("jax", "diffrax"):
        return Jax(state0, steps, name)
    return Brian2(state0, steps, brian2_method, ieee=name == "brian2-ieee")


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--peers", default=",".join(PEERS), help=f"comma list of {', '.join(PEERS)}")
    p.add_argument("--batches", default="1,8,256,4096")
    p.add_argument("--system-steps", type=float, default=4e5, help="system-steps per timed round and peer")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument(
        "--brian2-method",
        default="stages",
        choices=("stages", "rk4"),
        help="RK4 stages written out as statements, or Brian2's rk4 state updater (minutes of sympy per batch)",
    )
    p.add_argument("--json", default=None, help="also write the results here")
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    os.environ["NEUROBODY_CACHE"] = tempfile.mkdtemp(prefix="bench_peers_")  # the fused step compiles cold
    names = [n for n in args.peers.split(",") if n]
    missing = [n for n in names if importlib.util.find_spec(REQUIRES[n]) is None]
    for n in missing:
        print(f"{n}: not installed, skipped (pip install -c constraints.txt -e '.[peers]')")
    names = [n for n in names if n not in missing]
    print(
        f"paper circuit, N = {N}, RK4, dt {DT}, float64, learning on, one thread; torch {torch.__version__};"
        f" load {os.getloadavg()[0]:.1f}"
    )
    results: dict = {"dt": DT, "load": os.getloadavg()[0], "rows": []}
    for batch in (int(b) for b in args.batches.split(",")):
        steps = max(int(args.system_steps // batch), AGREE_STEPS) // AGREE_STEPS * AGREE_STEPS
        fused = Fused(batch, steps)
        reference, state0 = ref.from_framework(fused.agreed.state, N), ref.from_framework(fused.state0, N)
        peers = {"fused": fused} | {n: make_peer(n, state0, steps, args.brian2_method) for n in names}
        rates: dict[str, list[float]] = {n: [] for n in peers}
        for _ in range(args.rounds):
            for n, peer in peers.items():
                rates[n].append(peer.rate())
        for n, peer in peers.items():
            g = gap(reference if n == "fused" else peer.agreed, reference)
            ratio = statistics.median(r / f for r, f in zip(rates[n], rates["fused"], strict=True))
            verdict = "" if n == "fused" else f"  agreement {g:.1e} ({'meets' if g <= GOAL_AGREEMENT else 'misses'})"
            print(
                f"B={batch:<5d} {n:11s} {max(rates[n]):12,.0f} system-steps/s  x{ratio:6.3f} fused"
                f"  compile {peer.compile_s:5.1f} s{verdict}"
            )
            row = {"batch": batch, "peer": n, "rate": max(rates[n]), "ratio_to_fused": ratio}
            results["rows"].append(row | {"compile_s": peer.compile_s, "agreement": g, "steps": steps})
    results["load_end"] = os.getloadavg()[0]
    print(f"load at the end {results['load_end']:.1f}")
    return save_results(results, args.json)


if __name__ == "__main__":
    main()
