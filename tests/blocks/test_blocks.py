"""The neural blocks against their equations (Shim & Husbands 2015, eqs 1-12 and 17-25)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from neurobody import Block, Circuit, Port, Transition, rk4_step
from neurobody.block import register_parameters
from neurobody.blocks import (
    CPG,
    EPS_STABLE,
    P_BVP,
    PAPER_CENTERS,
    PAPER_HEIGHTS,
    PERIOD,
    SAM,
    Z_STABLE,
    AlphaMotorNeuron,
    BifurcationController,
    LandscapePerformance,
    LowPass,
    MuscleAfferents,
    PhaseMonitor,
    ReflexPlasticity,
    SpeedPerformance,
    golgi_tension,
    homosynaptic_weights,
    landscape,
    limit_cycle,
    phase_angle,
)
from neurobody.blocks.bifurcation import z_of_mu

B = 5
F64 = torch.float64
CPU = torch.device("cpu")


def rand(*shape, seed=0, low=-1.0, high=1.0):
    g = torch.Generator().manual_seed(seed)
    return low + (high - low) * torch.rand(*shape, generator=g, dtype=F64)


def wrap(a):
    """Wrap to [-pi, pi) (numpy)."""
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def integrate(circuit, state, dt, steps, t0=0.0):
    """Step a circuit with RK4 and its discrete updates; returns the final (yc, yd) and the events."""
    yc, yd = circuit.pack(state)
    events = []
    t = torch.tensor(t0, dtype=F64)
    for _ in range(steps):
        yc1 = rk4_step(lambda _t, y, yd=yd: circuit.derivative(y, yd), t, yc, dt)
        yc, yd, ev = circuit.update(yc, yd, yc1, yd, t, dt)
        events.append(ev)
        t = t + dt
    return yc, yd, events


def distance_to_polyline(xs, ys, x, y):
    """Distance from (x, y) to the closed polyline through the samples (xs, ys)."""
    p0 = np.stack([xs, ys], axis=1)
    d = np.roll(p0, -1, axis=0) - p0
    s = np.clip(((np.array([x, y]) - p0) * d).sum(axis=1) / (d * d).sum(axis=1), 0.0, 1.0)
    return np.hypot(*(p0 + s[:, None] * d - np.array([x, y])).T).min()


# -- CPG, eqs (1)-(3) --------------------------------------------------------------------------


def test_limit_cycle_reproduces_paper_constants():
    cycle = limit_cycle()
    assert abs(cycle.period - 8.113) < 0.002
    assert abs(cycle.period - PERIOD) < 1e-3
    assert abs(cycle.mean_square_x - 1.3932) < 5e-4
    assert abs(cycle.mean_x) < 1e-3
    assert cycle.x.shape == cycle.y.shape == (round(cycle.period / 1e-3),)
    assert abs(cycle.x[0]) < 1e-6 and cycle.x[1] > 0  # starts at an upward zero crossing
    assert limit_cycle() is cycle  # cached


def test_cpg_derivative_matches_equations():
    n = 3
    tau = rand(B, seed=1, low=0.5, high=2.0)
    delta = rand(B, n, seed=2, low=0.0, high=0.05)
    cpg = CPG(n, tau=tau, delta=delta)
    x, y, i = rand(B, n, seed=3, high=2.0), rand(B, n, seed=4, high=2.0), rand(B, n, seed=5)
    z = rand(B, 1, seed=6, low=0.4, high=0.75)
    d = cpg.derivative({"x": x, "y": y}, {"I": i, "z": z})
    a, b, c, eps, x_t, y_t = 0.7, 0.675, 1.75, 0.022, -0.21387, 0.72019
    for k in range(B):
        for j in range(n):
            xx, yy = float(x[k, j]) + x_t, float(y[k, j]) + y_t
            ii, zz, tk = float(i[k, j]), float(z[k, 0]), float(tau[k])
            dx = (c * (xx - xx**3 / 3 - yy + zz) + float(delta[k, j]) * (ii - xx)) / tk
            dy = ((xx - b * yy + a) / c + eps * ii) / tk
            assert d["x"][k, j].item() == pytest.approx(dx, rel=1e-12, abs=1e-12)
            assert d["y"][k, j].item() == pytest.approx(dy, rel=1e-12, abs=1e-12)
    assert cpg.state_output({"x": x, "y": y})["x"] is x


def test_cpg_initial_state_on_cycle_at_requested_phase():
    n = 3
    phase = rand(B, n, seed=7, low=-math.pi, high=math.pi)
    phase[0] = torch.tensor([0.0, math.pi - 1e-9, -math.pi])
    a = torch.tensor([0.7, 0.7, 0.71, 0.7, 0.71])  # two limit cycles in one batch
    cpg = CPG(n, a=a, initial_phase=phase)
    s = cpg.initial_state(B, F64, CPU)
    got = phase_angle(s["x"], s["y"], math.pi)
    assert np.abs(wrap(got.numpy() - phase.numpy())).max() < 1e-6
    for k in range(B):
        cycle = limit_cycle(a=float(a[k]))
        for j in range(n):
            assert distance_to_polyline(cycle.x, cycle.y, s["x"][k, j].item(), s["y"][k, j].item()) < 1e-6
    # the default phase 0 with offset pi lies on the negative x axis
    s0 = CPG(2).initial_state(1, F64, CPU)
    assert s0["x"][0, 0] < 0 and abs(s0["y"][0, 0].item()) < 1e-9


def test_cpg_and_phase_monitor_compose_in_a_circuit():
    """Isolated CPGs on one cycle keep their phase differences; the monitor measures them each period."""
    n = 3
    phase = torch.tensor([[0.0, 1.0, -2.0], [0.0, 3.0, -3.1]], dtype=F64)
    circuit = Circuit(
        blocks={"cpg": CPG(n, initial_phase=phase), "phase": PhaseMonitor(n)},
        wires=["cpg.x -> phase.x", "cpg.y -> phase.y"],
        constants={"cpg.I": 0.0, "cpg.z": Z_STABLE},
    )
    state = circuit.initial_state(2)
    dt = PERIOD / 800
    yc, yd, events = integrate(circuit, state, dt, 800)
    # after a period the oscillators are back where they started
    after = circuit.to_tensordict(yc, yd)["cpg"]
    assert torch.allclose(after["x"], state["cpg", "x"], atol=1e-4)
    assert torch.allclose(after["y"], state["cpg", "y"], atol=1e-4)
    _, _, more = integrate(circuit, circuit.to_tensordict(yc, yd), dt, 50, t0=PERIOD)
    fired = [(e["phase.phase"].time, e["phase.phase"].values) for e in events + more if e["phase.phase"].mask.all()]
    assert fired
    for _, values in fired:
        assert np.abs(wrap(values.numpy() - phase[:, 1:].numpy())).max() < 2e-3
    assert np.abs(fired[-1][0].numpy() - PERIOD).max() < 2e-3


# -- SAM, eqs (4)-(7) --------------------------------------------------------------------------


@pytest.mark.parametrize("amplitude", ["rms", "abs"])
def test_sam_matches_equations(amplitude):
    n = 3
    tau_h = rand(B, seed=8, low=5.0, high=50.0)
    ib_sign = torch.tensor([-1.0, 1.0, -1.0, 1.0, 0.5], dtype=F64)
    sam = SAM(n, tau_h=tau_h, ib_sign=ib_sign, amplitude=amplitude)
    state = {k: rand(B, n, seed=10 + i) for i, k in enumerate(("A", "B", "s_mean", "I_mean"))}
    state["I_msq"] = rand(B, n, seed=20, low=0.0, high=2.0)
    inputs = {k: rand(B, n, seed=30 + i) for i, k in enumerate(("ia", "ii", "ib"))}
    out = sam.output(state, inputs)
    d = sam.derivative(state, inputs)
    for k in range(B):
        for j in range(n):
            v = {name: float(t[k, j]) for name, t in {**state, **inputs}.items()}
            s = float(ib_sign[k]) * v["ib"] + 0.6 * (v["ia"] + v["ii"])
            i = (s - v["s_mean"]) * math.exp(v["A"]) + (v["s_mean"] + v["B"])
            amp = math.sqrt(v["I_msq"]) if amplitude == "rms" else abs(i - v["I_mean"])
            th = float(tau_h[k])
            expected = {
                "A": (math.sqrt(P_BVP) - amp) / th,
                "B": -v["I_mean"] / th,
                "s_mean": (s - v["s_mean"]) / th,
                "I_mean": (i - v["I_mean"]) / th,
                "I_msq": ((i - v["I_mean"]) ** 2 - v["I_msq"]) / th,
            }
            assert out["s"][k, j].item() == pytest.approx(s, abs=1e-12)
            assert out["I"][k, j].item() == pytest.approx(i, abs=1e-12)
            for name, e in expected.items():
                assert d[name][k, j].item() == pytest.approx(e, abs=1e-12), name


def test_sam_initial_state_in_a_circuit():
    n = 2
    values = {k: rand(B, n, seed=40 + i) for i, k in enumerate(("ia", "ii", "ib"))}
    circuit = Circuit(blocks={"sam": SAM(n)}, constants={f"sam.{k}": v for k, v in values.items()})
    state = circuit.initial_state(B)["sam"]
    s = -values["ib"] + 0.6 * (values["ia"] + values["ii"])
    assert torch.allclose(state["s_mean"], s) and torch.allclose(state["I_mean"], s)
    for k in ("A", "B", "I_msq"):
        assert (state[k] == 0).all()
    yc, yd = circuit.pack(circuit.initial_state(B))
    out = circuit.evaluate(circuit.unpack(yc, yd), yc)
    assert torch.allclose(out["sam"]["I"], s)


def test_sam_calibrates_amplitude_and_offset():
    """A sinusoid of offset 0.5 and amplitude 0.2 is mapped to zero mean and the BVP's RMS amplitude."""
    n, tau_h, omega, dt = 1, 4.0, 2 * math.pi, 0.05
    sam = SAM(n, tau_h=tau_h)
    zero = torch.zeros(1, n, dtype=F64)

    def inputs(t):
        return {"ia": zero, "ii": zero, "ib": -(0.5 + 0.2 * torch.sin(omega * t)).reshape(1, 1)}

    names = [p.name for p in sam.state_ports]
    state = sam.refine_initial_state(sam.initial_state(1, F64, CPU), inputs(torch.tensor(0.0)))
    y = torch.cat([state[k] for k in names], dim=1)

    def f(t, y):
        st = dict(zip(names, y.split(1, dim=1), strict=True))
        d = sam.derivative(st, inputs(t))
        return torch.cat([d[k] for k in names], dim=1)

    t = torch.tensor(0.0, dtype=F64)
    trace = []
    for _ in range(round(80 / dt)):
        y = rk4_step(f, t, y, dt)
        t = t + dt
        trace.append(sam.output(dict(zip(names, y.split(1, dim=1), strict=True)), inputs(t))["I"].item())
    last = np.array(trace[-round(4 / dt) :])  # four periods
    assert abs(last.mean()) < 0.01
    assert abs(last.std() - math.sqrt(P_BVP)) < 0.01 * math.sqrt(P_BVP)


# -- bifurcation, eqs (8)-(10) ----------------------------------------------------------------


def test_bifurcation_z_and_mu():
    ctrl = BifurcationController()
    assert ctrl.tau_mu.item() == pytest.approx(PERIOD) and ctrl.tau_e.item() == pytest.approx(5 * PERIOD)
    mu = torch.tensor([[0.0], [0.0005], [EPS_STABLE], [0.002], [0.5]], dtype=F64)
    e_d = rand(B, 1, seed=50, low=0.1, high=1.0)
    z = ctrl.state_output({"mu": mu, "E_d": e_d})["z"][:, 0].tolist()
    assert z[:3] == pytest.approx([0.73] * 3)
    assert z[3:] == pytest.approx([0.73 - 0.32 * 0.002, 0.73 - 0.32 * 0.5])
    assert z_of_mu(mu)[:, 0].tolist() == pytest.approx(z)  # the same eq (8) for a fixed mu
    e = rand(B, 1, seed=51, low=0.0, high=1.5)
    d = ctrl.derivative({"mu": mu, "E_d": e_d}, {"E": e})["mu"]
    for k in range(B):
        g = 1 / (1 + math.exp(16 * float(e[k] / e_d[k]) - 8))
        assert d[k, 0].item() == pytest.approx((g - float(mu[k])) / PERIOD, abs=1e-12)


@pytest.mark.parametrize("ratio", [None, 25.0])
@pytest.mark.parametrize("rule", ["text", "printed"])
def test_bifurcation_ed_rules(rule, ratio):
    """Eq (10): tau_d is tau_E in the fast direction and ed_ratio tau_E (5 as printed) in the slow
    one, the fall under the text's reading and the rise under the printed Heaviside."""
    tau_e = torch.tensor([10.0, 20.0], dtype=F64)
    kwargs = {} if ratio is None else {"ed_ratio": ratio}
    ctrl = BifurcationController(tau_e=tau_e, ed_rule=rule, **kwargs)
    state = {"mu": torch.zeros(2, 1, dtype=F64), "E_d": torch.full((2, 1), 0.5, dtype=F64)}
    rising = ctrl.derivative(state, {"E": torch.full((2, 1), 1.0, dtype=F64)})["E_d"][:, 0]
    falling = ctrl.derivative(state, {"E": torch.full((2, 1), 0.2, dtype=F64)})["E_d"][:, 0]
    slow = 5.0 if ratio is None else ratio
    up, down = (1.0, slow) if rule == "text" else (slow, 1.0)
    assert rising.tolist() == pytest.approx((0.5 / (up * tau_e)).tolist())
    assert falling.tolist() == pytest.approx((-0.3 / (down * tau_e)).tolist())


def test_bifurcation_ed_floor_is_a_minimum_aspiration():
    """With ``ed_floor``, eq (10) relaxes E_d towards max(E, ed_floor): above the floor it is eq
    (10) unchanged; below it E_d falls only to the floor, and rises back to it from below."""
    floor = torch.tensor([0.0, 0.1, 0.1, 0.1], dtype=F64)
    ctrl = BifurcationController(ed_floor=floor)
    tau = ctrl.tau_e.item()
    e_d = torch.tensor([[0.3], [0.3], [0.3], [0.05]], dtype=F64)
    e = torch.tensor([[0.02], [0.02], [0.5], [0.02]], dtype=F64)
    d = ctrl.derivative({"mu": torch.zeros(4, 1, dtype=F64), "E_d": e_d}, {"E": e})["E_d"][:, 0]
    expected = [(0.02 - 0.3) / (5 * tau), (0.1 - 0.3) / (5 * tau), (0.5 - 0.3) / tau, (0.1 - 0.05) / tau]
    assert d.tolist() == pytest.approx(expected, abs=1e-15)
    # mu still follows G(E / E_d) of the actual performance, not of the floor
    mu = ctrl.derivative({"mu": torch.zeros(4, 1, dtype=F64), "E_d": e_d}, {"E": e})["mu"][:, 0]
    assert mu[1].item() == pytest.approx(1 / (1 + math.exp(16 * 0.02 / 0.3 - 8)) / PERIOD)


def test_bifurcation_initial_state_and_events():
    ctrl = BifurcationController(initial_ed=torch.tensor([0.1, 0.2, 0.3, 0.4]))
    circuit = Circuit(blocks={"bif": ctrl}, constants={"bif.E": 0.5})
    state = circuit.initial_state(4)["bif"]
    assert (state["mu"] == 0).all() and state["E_d"][:, 0].tolist() == pytest.approx([0.1, 0.2, 0.3, 0.4])
    # a synthetic step: enter, exit, stay stable, stay unstable
    mu0 = torch.tensor([[0.003], [0.0005], [0.0002], [0.5]], dtype=F64)
    mu1 = torch.tensor([[0.0005], [0.0015], [0.0008], [0.4]], dtype=F64)
    e_d1 = torch.tensor([[0.6], [0.7], [0.8], [0.9]], dtype=F64)
    e1 = torch.tensor([[1.0], [1.1], [1.2], [1.3]], dtype=F64)
    new, events = ctrl.update(
        Transition({"mu": mu0, "E_d": e_d1}, {"mu": mu1, "E_d": e_d1}, {"E": e1}, {"E": e1}, torch.tensor(10.0), 0.1)
    )
    assert new == {}
    assert events["enter"].mask.tolist() == [True, False, False, False]
    assert events["exit"].mask.tolist() == [False, True, False, False]
    assert events["enter"].time[0].item() == pytest.approx(10.0 + 0.1 * (0.003 - 0.001) / (0.003 - 0.0005))
    assert events["exit"].time[1].item() == pytest.approx(10.0 + 0.1 * (0.001 - 0.0005) / (0.0015 - 0.0005))
    assert events["enter"].values.tolist() == torch.cat([e_d1, e1], dim=1).tolist()


# -- motor neurons and afferents, eqs (17)-(19) ------------------------------------------------


def test_homosynaptic_weights():
    expected = [[1, 1, 0, 0, 0, 0], [0, 0, 1, 1, 0, 0], [0, 0, 0, 0, 1, 1]]
    assert homosynaptic_weights(3).tolist() == expected


def test_alpha_motor_neuron():
    n = 3
    g = rand(B, seed=60, low=0.0, high=0.5)
    motor = AlphaMotorNeuron(n, g=g)
    drive, s, w = rand(B, n, seed=61), rand(B, 2 * n, seed=62), rand(B, n, 2 * n, seed=63)
    alpha = motor.output({}, {"drive": drive, "afferents": s, "weights": w})["alpha"]
    for k in range(B):
        for i in range(n):
            e = float(drive[k, i]) + float(g[k]) * sum(float(w[k, i, p] * s[k, p]) for p in range(2 * n))
            assert alpha[k, i].item() == pytest.approx(e, abs=1e-12)


def test_muscle_afferents():
    n = 3
    ref = rand(B, n, seed=70, low=0.8, high=1.2)
    scale = rand(B, seed=71, low=0.5, high=1.5)
    aff = MuscleAfferents(n, reference_length=ref, scale_length=scale)
    length, velocity = rand(B, n, seed=72, low=0.5, high=1.5), rand(B, n, seed=73)
    out = aff.output({}, {"length": length, "velocity": velocity})
    for k in range(B):
        for j in range(n):
            v, r = float(velocity[k, j]), float(scale[k])
            ia = math.copysign(math.sqrt(abs(v) / r), v)
            ii = (float(length[k, j]) - float(ref[k, j])) / r
            assert out["ia"][k, j].item() == pytest.approx(ia, abs=1e-12)
            assert out["ii"][k, j].item() == pytest.approx(ii, abs=1e-12)
            # eq (19): afferent p (1-based) belongs to muscle ceil(p / 2); odd p is Ia, even p is II
            assert out["afferents"][k, 2 * j].item() == pytest.approx(ia, abs=1e-12)
            assert out["afferents"][k, 2 * j + 1].item() == pytest.approx(ii, abs=1e-12)
    assert golgi_tension(torch.tensor(1.5), 1.0, torch.tensor(1.2), 1.0).item() == pytest.approx(1.5 * 0.2)


# -- reflex plasticity, eqs (11)-(12) ----------------------------------------------------------


def test_plasticity_matches_equations():
    n = 2
    gain = torch.tensor([1.0, 0.0, 2.0, 0.5, 1.0], dtype=F64)
    tau_h = rand(B, seed=80, low=10.0, high=50.0)
    learn = ReflexPlasticity(n, tau_h=tau_h, tau_eta=3.0, gain=gain)
    state = {
        "w": rand(B, n, 2 * n, seed=81),
        "eta": rand(B, 1, seed=82, low=0.0, high=1.0),
        "target_mean": rand(B, n, seed=83),
        "afferent_mean": rand(B, 2 * n, seed=84),
    }
    mu = torch.tensor([[0.0], [0.0005], [0.002], [0.5], [EPS_STABLE]], dtype=F64)
    inputs = {"target": rand(B, n, seed=85), "afferents": rand(B, 2 * n, seed=86), "mu": mu}
    d = learn.derivative(state, inputs)
    w, s, sbar = state["w"].numpy(), inputs["afferents"].numpy(), state["afferent_mean"].numpy()
    for k in range(B):
        eta = float(state["eta"][k])
        for i in range(n):
            err = float(inputs["target"][k, i] - state["target_mean"][k, i])
            err -= sum(w[k, i, m] * (s[k, m] - sbar[k, m]) for m in range(2 * n))
            for j in range(2 * n):
                e = float(gain[k]) * eta * err * (s[k, j] - sbar[k, j])
                assert d["w"][k, i, j].item() == pytest.approx(e, abs=1e-12)
        h = 1.0 if float(mu[k]) < EPS_STABLE else 0.0
        assert d["eta"][k, 0].item() == pytest.approx((h - eta) / 3.0, abs=1e-12)
    assert torch.allclose(d["target_mean"], (inputs["target"] - state["target_mean"]) / tau_h[:, None])
    assert torch.allclose(d["afferent_mean"], (inputs["afferents"] - state["afferent_mean"]) / tau_h[:, None])
    assert (d["w"][1] == 0).all()  # gain 0
    assert learn.state_output(state)["weights"] is state["w"]


class Sinusoids(Block):
    """Test source: ``S = offset + amp * cos(omega t + phase)`` as a harmonic oscillator."""

    def __init__(self, omega, amp, offset, phase):
        super().__init__()
        m = len(omega)
        values = {"omega": omega, "amp": amp, "offset": offset, "phase": phase}
        register_parameters(self, m, **{k: torch.tensor([v], dtype=F64) for k, v in values.items()})
        self.state_ports = (Port("c", (m,)), Port("s", (m,)))
        self.output_ports = (Port("S", (m,), feedthrough=False),)

    def derivative(self, state, inputs):
        return {"c": -self.omega * state["s"], "s": self.omega * state["c"]}

    def state_output(self, state):
        return {"S": self.offset + self.amp * state["c"]}

    def initial_state(self, batch, dtype, device):
        phase = self.phase.to(dtype=dtype, device=device).expand(batch, -1)
        return {"c": torch.cos(phase), "s": torch.sin(phase)}


def test_plasticity_learns_a_linear_target_in_a_circuit():
    """LMS: with target = W* S, the weights converge to W* (gain 3); gain 0 keeps them."""
    n = 2
    w_star = torch.tensor([[0.5, -1.0, 2.0, 0.3], [-0.7, 0.2, 0.0, 1.5]], dtype=F64)
    source = Sinusoids(
        omega=[0.9, 1.3, 1.9, 2.6], amp=[1.0, 0.8, 1.2, 0.9], offset=[0.3, -0.2, 0.5, 0.1], phase=[0, 1, 2, 3]
    )
    circuit = Circuit(
        blocks={
            "src": source,
            "target": AlphaMotorNeuron(n, g=1.0),
            "learn": ReflexPlasticity(n, tau_h=3.0, tau_eta=1.0, gain=torch.tensor([3.0, 0.0])),
        },
        wires=["src.S -> target.afferents", "src.S -> learn.afferents", "target.alpha -> learn.target"],
        constants={"target.drive": 0.0, "target.weights": w_star, "learn.mu": 0.0},
    )
    state = circuit.initial_state(2)
    yc, yd, _ = integrate(circuit, state, 0.05, 1200)
    final = circuit.to_tensordict(yc, yd)["learn"]
    assert final["eta"][0, 0].item() == pytest.approx(1.0, abs=1e-6)
    assert torch.allclose(final["w"][0], w_star, atol=1e-3)
    assert torch.equal(final["w"][1], homosynaptic_weights(n))


# -- filters, performance ----------------------------------------------------------------------


def test_lowpass_in_a_circuit():
    u = rand(B, 3, seed=90)
    tau = rand(B, 3, seed=91, low=0.5, high=2.0)
    circuit = Circuit(blocks={"f": LowPass(3, tau=tau)}, constants={"f.u": u})
    state = circuit.initial_state(B)
    assert torch.equal(state["f", "y"], u)
    y = rand(B, 3, seed=92)
    assert torch.allclose(LowPass(3, tau=tau).derivative({"y": y}, {"u": u})["y"], (u - y) / tau)


def test_landscape_performance_matches_equations():
    variance = torch.tensor([0.4, 0.3, 0.5, 0.4, 0.2], dtype=F64)
    perf = LandscapePerformance(variance=variance, tau_e=10.0)
    phi = rand(B, 2, seed=100, low=-math.pi, high=math.pi)
    phi[0] = torch.tensor([-1.4, -1.3])  # peak A
    phi[1] = torch.tensor([3.1, -3.1])  # near the corner, next to nothing; wraps across +-pi
    valid = torch.tensor([[1.0], [1.0], [1.0], [0.0], [1.0]], dtype=F64)
    e = rand(B, 1, seed=101, low=0.0, high=1.0)
    p = perf.output({"E": e}, {"phi": phi, "valid": valid})["P"][:, 0]
    for k in range(B):
        expected = 0.0
        for (x0, y0), m in zip(PAPER_CENTERS, PAPER_HEIGHTS, strict=True):
            dx = min(2 * math.pi - abs(float(phi[k, 0]) - x0), abs(float(phi[k, 0]) - x0))
            dy = min(2 * math.pi - abs(float(phi[k, 1]) - y0), abs(float(phi[k, 1]) - y0))
            expected += m * math.exp(-(dx**2 + dy**2) / (2 * float(variance[k])))
        assert p[k].item() == pytest.approx(float(valid[k]) * expected, abs=1e-12)
    assert p[0].item() > 1.0  # at A, plus the tails of the others
    d = perf.derivative({"E": e}, {"phi": phi, "valid": valid})["E"][:, 0]
    assert d.tolist() == pytest.approx(((p - e[:, 0]) / 10.0).tolist())
    # the pure function on a grid, wrapping at the torus seam
    grid = torch.stack(torch.meshgrid(torch.linspace(-3, 3, 7), torch.linspace(-3, 3, 5), indexing="ij"), dim=-1)
    centers, heights = torch.tensor([[math.pi - 0.1, 0.0]]), torch.tensor([1.0])
    values = landscape(grid.to(F64), centers.to(F64), heights.to(F64), 0.4)
    assert values.shape == (7, 5)
    near_seam = landscape(torch.tensor([[-math.pi + 0.1, 0.0]], dtype=F64), centers.to(F64), heights.to(F64), 0.4)
    assert near_seam.item() == pytest.approx(math.exp(-(0.2**2) / 0.8))


def test_speed_performance():
    scale = rand(B, seed=110, low=0.5, high=2.0)
    perf = SpeedPerformance(dim=3, tau_e=4.0, scale=scale)
    v_mean, v = rand(B, 3, seed=111), rand(B, 3, seed=112)
    e = perf.state_output({"v_mean": v_mean})["E"][:, 0]
    assert torch.allclose(e, scale * v_mean.norm(dim=1))
    assert torch.allclose(perf.derivative({"v_mean": v_mean}, {"com_vel": v})["v_mean"], (v - v_mean) / 4.0)
    assert (perf.initial_state(B, F64, CPU)["v_mean"] == 0).all()


# -- phase monitor -----------------------------------------------------------------------------


@pytest.mark.parametrize("definition", ["angle", "timing"])
def test_phase_monitor_on_uniform_rotation(definition):
    """Oscillators at x = cos, y = sin of known phases: phi is the known difference, also across the wrap."""
    n, period, dt, offset = 3, 5.0, 0.07, math.pi
    omega = 2 * math.pi / period
    # differences 0.5, -2.6 | 3.0, 2.0 | 3.12 (oscillator 2 wraps from +pi to -pi during the step of
    # oscillator 1's first crossing, f = 0.74), 4.9 (-1.38 after wrapping)
    start = torch.tensor([[-0.3, 0.2, -2.9], [-1.0, 2.0, 1.0], [-2.0, 1.12, 2.9]], dtype=F64)
    monitor = PhaseMonitor(n, definition=definition, offset=offset)
    state = monitor.initial_state(3, F64, CPU)
    assert (state["valid"] == 0).all()

    def oscillators(t):
        theta = start + omega * t - offset  # phase_angle adds the offset back
        return {"x": torch.cos(theta), "y": torch.sin(theta)}

    fired = []
    steps = round(2.5 * period / dt)
    for k in range(steps):
        t = torch.tensor(k * dt, dtype=F64)
        new, events = monitor.update(Transition(state, state, oscillators(t), oscillators(t + dt), t, dt))
        state = {**state, **new}
        fired.append(events["phase"])
    expected_phi = wrap(start[:, 1:].numpy() - start[:, :1].numpy())
    for b in range(3):
        # oscillator 1 crosses zero at omega t + start = 2 pi m
        crossings = [(2 * math.pi * m - start[b, 0].item()) / omega for m in range(4)]
        crossings = [c for c in crossings if c < steps * dt]
        times = [e.time[b].item() for e in fired if e.mask[b]]
        values = [e.values[b].numpy() for e in fired if e.mask[b]]
        # "timing" needs oscillator 1's period: valid from its second crossing
        expected_times = crossings if definition == "angle" else crossings[1:]
        assert times == pytest.approx(expected_times, abs=1e-9)
        for v in values:
            assert np.abs(wrap(v - expected_phi[b])).max() < 1e-9
        assert state["phi"][b].numpy() == pytest.approx(values[-1])
        assert state["last_cross"][b, 0].item() == pytest.approx(crossings[-1])
    assert (state["valid"] == 1).all()
    assert state["period"][:, 0].tolist() == pytest.approx([period] * 3)


# -- argument checks ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "make, name",
    [
        (lambda: CPG(0), "n"),
        (lambda: CPG(3, tau=0.0), "tau"),
        (lambda: CPG(3, tau=torch.tensor([1.0, -1.0])), "tau"),
        (lambda: SAM(3, tau_h=-1.0), "tau_h"),
        (lambda: SAM(3, amplitude="peak"), "amplitude"),
        (lambda: BifurcationController(tau_mu=0.0), "tau_mu"),
        (lambda: BifurcationController(tau_e=-2.0), "tau_e"),
        (lambda: BifurcationController(ed_rule="slow"), "ed_rule"),
        (lambda: BifurcationController(initial_ed=0.0), "initial_ed"),
        (lambda: BifurcationController(ed_floor=-0.1), "ed_floor"),
        (lambda: BifurcationController(ed_ratio=0.5), "ed_ratio"),
        (lambda: BifurcationController(ed_ratio=math.inf), "ed_ratio"),
        (lambda: BifurcationController(ed_floor=math.nan), "ed_floor"),
        (lambda: AlphaMotorNeuron(0), "n"),
        (lambda: MuscleAfferents(2, scale_length=0.0), "scale_length"),
        (lambda: ReflexPlasticity(2, tau_eta=0.0), "tau_eta"),
        (lambda: ReflexPlasticity(2.5), "n"),
        (lambda: LowPass(2, tau=0.0), "tau"),
        (lambda: PhaseMonitor(1), "n"),
        (lambda: PhaseMonitor(3, definition="zero"), "definition"),
        (lambda: LandscapePerformance(variance=0.0), "variance"),
        (lambda: LandscapePerformance(heights=(1.0, 2.0)), "heights"),
        (lambda: LandscapePerformance(centers=()), "centers"),
        (lambda: SpeedPerformance(dim=0), "dim"),
        (lambda: SpeedPerformance(tau_e=0.0), "tau_e"),
        (lambda: limit_cycle(dt=0.0), "dt"),
    ],
)
def test_bad_arguments_raise(make, name):
    with pytest.raises(ValueError, match=name):
        make()
