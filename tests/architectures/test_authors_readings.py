"""The readings of the first author's later simulator against their equations: the two-level
aspiration (eqs 9'-10'), the least-mean-squares learning with a bias and its error feedback
(eqs 11', 17'), the phases at maxima of x; the preset that stacks them, its sourced departures,
and the fused step on it."""

from __future__ import annotations

import math

import pytest
import torch

from bodies.massspring import MassSpring
from neurobody import Circuit, Simulator, Transition
from neurobody.architectures import PaperConfig, paper_circuit
from neurobody.architectures.paper import AUTHORS_EPS_STABLE, AUTHORS_READINGS, PRESETS
from neurobody.blocks import PERIOD, AlphaMotorNeuron, BifurcationController, PhaseMonitor, ReflexPlasticity
from neurobody.experiments.massspring import massspring_circuit
from neurobody.fused import compiler

F64 = torch.float64


def col(*values: float) -> torch.Tensor:
    return torch.tensor(values, dtype=F64)[:, None]


def g_between(e: float, e_min: float, e_d: float) -> float:
    return 1.0 / (1.0 + math.exp((16.0 / (e_d - e_min)) * (e - 0.5 * (e_d + e_min))))


# -- the aspiration, eqs (9')-(10') -------------------------------------------------------------


def test_two_level_aspiration_both_branches_of_each_level():
    ctrl = BifurcationController(aspiration="two_level", tau_mu=0.2 * PERIOD, tau_e=PERIOD, ed_ratio=50.0)
    mu, e_d, e_min = col(0.3, 0.3, 0.6, 0.6), col(0.5, 0.5, 0.5, 0.5), col(0.1, 0.1, 0.1, 0.1)
    e = col(0.7, 0.2, 0.05, 0.1)  # above E_d; between; below E_min; at E_min
    d = ctrl.derivative({"mu": mu, "E_d": e_d, "E_min": e_min}, {"E": e})
    t = PERIOD
    want_ed = [
        (0.7 - 0.5) / t,
        0.3 * (0.2 - 0.5) / (50 * t),
        0.6 * (0.05 - 0.5) / (50 * t),
        0.6 * (0.1 - 0.5) / (50 * t),
    ]
    want_min = [(1 - 0.3) * (0.7 - 0.1) / (50 * t), (1 - 0.3) * (0.2 - 0.1) / (50 * t), (0.05 - 0.1) / t, 0.0]
    assert d["E_d"][:, 0].tolist() == pytest.approx(want_ed, abs=1e-15)
    assert d["E_min"][:, 0].tolist() == pytest.approx(want_min, abs=1e-15)
    want_mu = [(g_between(float(x), 0.1, 0.5) - float(m)) / (0.2 * t) for x, m in zip(e, mu, strict=True)]
    assert d["mu"][:, 0].tolist() == pytest.approx(want_mu, rel=1e-12)


def test_two_level_sigmoid_is_eq9_at_zero_lower_level():
    ctrl = BifurcationController(aspiration="two_level")
    e, e_d = col(0.0, 0.2, 0.5, 0.9), col(0.4, 0.4, 0.8, 0.6)
    between = ctrl.sigmoid_between(e, torch.zeros_like(e), e_d)
    torch.testing.assert_close(between, ctrl.sigmoid(e / e_d), rtol=1e-13, atol=1e-15)
    # the authors' stable threshold is G at E = E_d = 1, E_min = 0
    assert g_between(1.0, 0.0, 1.0) == pytest.approx(AUTHORS_EPS_STABLE, rel=1e-12)


def test_two_level_initial_state_and_ports():
    ctrl = BifurcationController(aspiration="two_level", initial_mu=0.5, initial_ed=0.01)
    circuit = Circuit(blocks={"bif": ctrl}, constants={"bif.E": 0.2})
    state = circuit.initial_state(3)["bif"]
    assert state["mu"][:, 0].tolist() == [0.5] * 3 and state["E_d"][:, 0].tolist() == [0.01] * 3
    assert state["E_min"][:, 0].tolist() == [0.0] * 3
    assert "E_min" in {p.name for p in ctrl.output_ports}
    assert "E_min" not in {p.name for p in BifurcationController().state_ports}
    with pytest.raises(ValueError, match="aspiration"):
        BifurcationController(aspiration="three_level")
    with pytest.raises(ValueError, match="initial_mu"):
        BifurcationController(initial_mu=1.5)


# -- learning, eqs (11') and (17') ----------------------------------------------------------------


def test_lms_learning_derivative_and_bias():
    n = 2
    plast = ReflexPlasticity(n, rule="lms", bias_rate=0.5, gain=1.0)
    w = torch.randn(1, n, 2 * n, dtype=F64, generator=torch.Generator().manual_seed(0))
    bias, eta = torch.tensor([[0.1, -0.2]], dtype=F64), torch.tensor([[0.8]], dtype=F64)
    x, u = torch.tensor([[0.5, -0.3]], dtype=F64), torch.tensor([[0.2, 0.4, -0.1, 0.3]], dtype=F64)
    d = plast.derivative({"w": w, "eta": eta, "bias": bias}, {"target": x, "afferents": u, "mu": col(0.0)})
    error = x - torch.einsum("bik,bk->bi", w, u) - bias
    torch.testing.assert_close(d["w"], 0.8 * error[..., None] * u[:, None, :], rtol=1e-14, atol=0)
    torch.testing.assert_close(d["bias"], 0.5 * 0.8 * error, rtol=1e-14, atol=0)
    assert set(d) == {"w", "eta", "bias"}  # no running means under the LMS rule
    assert plast.state_output({"w": w, "bias": bias})["bias"] is bias


def test_error_feedback_motor_neuron():
    n = 2
    alpha = AlphaMotorNeuron(n, g=0.3, feedback="error")
    drive, u = torch.tensor([[0.5, -0.3]], dtype=F64), torch.tensor([[0.2, 0.4, -0.1, 0.3]], dtype=F64)
    w, bias = torch.ones(1, n, 2 * n, dtype=F64), torch.tensor([[0.1, 0.2]], dtype=F64)
    out = alpha.output({}, {"drive": drive, "afferents": u, "weights": w, "bias": bias})["alpha"]
    torch.testing.assert_close(out, drive + 0.3 * (u.sum(dim=1, keepdim=True) + bias - drive), rtol=1e-14, atol=0)
    with pytest.raises(ValueError, match="feedback"):
        AlphaMotorNeuron(n, feedback="none")


def test_e_tau_sets_the_performance_integration():
    landscape = massspring_circuit(PaperConfig(e_tau=1.0)).blocks["performance"]
    assert float(landscape.tau_e) == pytest.approx(PERIOD)
    assert float(massspring_circuit(PaperConfig()).blocks["performance"].tau_e) == pytest.approx(5 * PERIOD)
    speed = paper_circuit(MassSpring(), PaperConfig(performance="speed", e_tau=1.0)).blocks["performance"]
    assert (
        speed.filtered
        and float(speed.tau_stroke) == pytest.approx(PERIOD)
        and float(speed.tau_e) == pytest.approx(5 * PERIOD)
    )
    with pytest.raises(ValueError, match="set one"):
        paper_circuit(MassSpring(), PaperConfig(performance="speed", e_tau=1.0, stroke_filter=1.0))


def test_lms_needs_the_drive_as_target():
    with pytest.raises(ValueError, match="learning_target='drive'"):
        massspring_circuit(PaperConfig(learning_rule="lms"))


# -- phases at maxima ---------------------------------------------------------------------------


def test_phases_at_maxima_of_sinusoids():
    """Three cosines of one period with known lags: the phase differences at every update are the
    lags (theta_j - theta_1, positive when j leads), up to the parabola's error at dt."""
    monitor = PhaseMonitor(3, definition="maxima")
    circuit = Circuit(blocks={"phase": monitor}, constants={"phase.x": torch.zeros(1, 3), "phase.y": torch.zeros(1, 3)})
    state = {k: v for k, v in circuit.initial_state(1)["phase"].items()}
    period, dt, lead = 8.0, 0.01, torch.tensor([0.0, 1.0, -2.0], dtype=F64)

    def x(t: float) -> torch.Tensor:
        return torch.cos(2 * math.pi * t / period + lead)[None]

    times, values = [], []
    for k in range(int(4 * period / dt)):
        t = k * dt
        new, events = monitor.update(
            Transition(state, state, {"x": x(t)}, {"x": x(t + dt)}, torch.tensor(t, dtype=F64), dt)
        )
        state = {**state, **new}
        if bool(events["phase"].mask[0]):
            times.append(float(events["phase"].time[0]))
            values.append(events["phase"].values[0].tolist())
    assert len(values) >= 6  # an update at every oscillator's maximum once all have two
    for v in values:
        assert v == pytest.approx([1.0, -2.0], abs=1e-4)
    # the events sit at maxima of one of the oscillators
    for t in times:
        assert min(abs(math.remainder(2 * math.pi * t / period + float(lj), 2 * math.pi)) for lj in lead) < 1e-4
    assert float(state["period"][0, 0]) == pytest.approx(period, abs=1e-6)


# -- the preset ---------------------------------------------------------------------------------


def test_authors_preset_and_sources():
    config = PaperConfig.authors()
    assert PRESETS["authors"]() == config
    for group in AUTHORS_READINGS.values():
        for k, v in group.items():
            assert getattr(config, k) == v
    departures = config.departures()
    assert config.unsourced() == []
    assert departures["aspiration"]["source"] == "authors' simulator"
    assert departures["ib_sign"]["source"] == "text reading"
    assert PaperConfig.authors("aspiration").learning_rule == "eq11"
    assert "eps_coupling" in PaperConfig.exploring().unsourced()
    note = config.departure_note(None)
    assert "readings from the authors' simulator" in note and "without a source" not in note
    with pytest.raises(ValueError, match="unknown groups"):
        PaperConfig.authors("noise")
    # a summary reads back into the same configuration
    mixed = PaperConfig.exploring(learning=torch.tensor([0.0, 1.0]))
    back = PaperConfig.from_summary(mixed.summary())
    assert back.summary() == mixed.summary()


@pytest.mark.skipif(compiler() is None, reason="the fused step needs a C++ compiler")
def test_authors_preset_fused_equals_eager():
    config = PaperConfig.authors(learning=torch.tensor([0.0, 1.0]), dt=0.02)
    circuit = massspring_circuit(config, initial_phase=torch.tensor([[0.0, 2.0, -2.0], [0.0, -2.5, 1.0]]))
    record = ["controller.mu", "controller.E_min", "performance.E", "plasticity.bias", "phase.phi"]
    runs = [
        Simulator(circuit, 0.02, record=record, every=25, chunk=50, stepping=c, progress=False).run(
            circuit.initial_state(2), 30.0
        )
        for c in ("eager", "fused")
    ]
    eager, fused = runs
    assert len(eager.events["phase.phase"]) >= 6
    for key in eager.records.keys(True, True):
        torch.testing.assert_close(fused.records[key], eager.records[key], rtol=0, atol=1e-12, msg=str(key))
    torch.testing.assert_close(
        torch.as_tensor(fused.events["phase.phase"].time),
        torch.as_tensor(eager.events["phase.phase"].time),
        rtol=0,
        atol=1e-12,
    )
