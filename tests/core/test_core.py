"""The framework core: integrators, circuits, the simulator and recorded runs."""

import math

import numpy as np
import pytest
import torch

from neurobody import Circuit, SimulationError, Simulator, WiringError, euler_step, rk4_step
from neurobody.recording import Run
from tests.helpers import CrossingCounter, Exploder, Gain, Oscillator


def _global_error(step, dt: float, t_end: float = 4.0) -> float:
    """Error at t_end for the harmonic oscillator q' = p, p' = -q from (1, 0) (analytic: cos, -sin)."""
    f = lambda t, y: torch.stack([y[..., 1], -y[..., 0]], dim=-1)  # noqa: E731
    y = torch.tensor([[1.0, 0.0]], dtype=torch.float64)
    for i in range(int(round(t_end / dt))):
        y = step(f, i * dt, y, dt)
    return abs(float(y[0, 0]) - math.cos(t_end)) + abs(float(y[0, 1]) + math.sin(t_end))


@pytest.mark.parametrize("step, order", [(rk4_step, 4), (euler_step, 1)])
def test_integrator_convergence_order(step, order):
    errors = [_global_error(step, dt) for dt in (0.1, 0.05, 0.025)]
    slopes = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    assert all(abs(s - order) < 0.1 for s in slopes), slopes


def test_rk4_is_the_classical_method_not_the_38_rule():
    # for y' = t^4 one step from 0 gives dt^5 * (stage weights . c^4): 5/24 for the classical
    # weights (1, 2, 2, 1)/6 at c = (0, 1/2, 1/2, 1), 11/54... for the 3/8 rule; exact is 1/5
    y1 = rk4_step(lambda t, y: y * 0 + t**4, 0.0, torch.zeros(1, dtype=torch.float64), 1.0)
    assert float(y1) == pytest.approx(5 / 24, abs=1e-15)


def _oscillator_circuit(omega=1.0):
    return Circuit({"osc": Oscillator(omega=omega)}, constants={"osc.f": 0.0})


def test_simulator_matches_analytic_solution_and_records():
    omega = torch.tensor([1.0, 2.0], dtype=torch.float64)
    circuit = _oscillator_circuit(omega)
    sim = Simulator(circuit, dt=0.01, record=["osc.q", "osc.p"], every=10, progress=False)
    run = sim.run(circuit.initial_state(2), 5.0)
    assert run.records.batch_size == torch.Size([2, 51])
    t = run.records["time"][0]
    np.testing.assert_allclose(run.records["osc", "q"][:, :, 0], torch.cos(omega[:, None] * t), atol=1e-7)
    np.testing.assert_allclose(
        run.records["osc", "p"][:, :, 0], -omega[:, None] * torch.sin(omega[:, None] * t), atol=1e-7
    )
    assert run.records["osc", "q"].dtype == torch.float64


def test_wiring_errors_name_the_culprit():
    osc = Oscillator()
    with pytest.raises(WiringError, match="no output 'x'"):
        Circuit({"osc": osc, "g": Gain()}, wires=["osc.x -> g.u"], constants={"osc.f": 0.0})
    with pytest.raises(WiringError, match="no block 'nope'"):
        Circuit({"osc": osc}, wires=["nope.q -> osc.f"])
    with pytest.raises(WiringError, match=r"unconnected input\(s\): osc.f"):
        Circuit({"osc": osc})
    with pytest.raises(WiringError, match="does not match"):
        Circuit({"osc": osc, "g": Gain(2)}, wires=["osc.q -> g.u", "g.y -> osc.f"])
    with pytest.raises(WiringError, match="more than once"):
        Circuit({"osc": osc}, constants={"osc.f": 0.0}, disconnected=["osc.f"])
    with pytest.raises(WiringError, match="algebraic loop"):
        Circuit({"osc": osc, "a": Gain(), "b": Gain()}, wires=["a.y -> b.u", "b.y -> a.u"], constants={"osc.f": 0.0})
    # a loop through a state-only output is fine
    Circuit({"osc": osc, "g": Gain(k=-1.0)}, wires=["osc.q -> g.u", "g.y -> osc.f"])


def test_bad_arguments():
    circuit = _oscillator_circuit()
    with pytest.raises(ValueError, match="dt must be > 0"):
        Simulator(circuit, dt=0.0)
    with pytest.raises(ValueError, match="unknown integrator"):
        Simulator(circuit, dt=0.1, method="rk45")
    with pytest.raises(KeyError, match="no state or output 'z'"):
        Simulator(circuit, dt=0.1, record=["osc.z"])
    sweep = _oscillator_circuit(torch.tensor([1.0, 2.0, 3.0]))
    with pytest.raises(ValueError, match="batch size 3"):
        sweep.initial_state(2)


def test_feedback_through_a_gain_block():
    # q'' = -q - 3q: omega^2 = 4 via the feedback wire
    circuit = Circuit({"osc": Oscillator(), "g": Gain(k=-3.0)}, wires=["osc.q -> g.u", "g.y -> osc.f"])
    run = Simulator(circuit, dt=0.01, record=["osc.q", "g.y"], every=100, progress=False).run(
        circuit.initial_state(1), 3.0
    )
    np.testing.assert_allclose(run.records["osc", "q"][0, :, 0], torch.cos(2 * run.records["time"][0]), atol=1e-7)
    np.testing.assert_allclose(run.records["g", "y"], -3 * run.records["osc", "q"])


def test_disconnected_input_reads_zero():
    circuit = Circuit({"osc": Oscillator()}, disconnected=["osc.f"])
    run = Simulator(circuit, dt=0.01, record=["osc.q"], every=50, progress=False).run(circuit.initial_state(1), 1.0)
    np.testing.assert_allclose(run.records["osc", "q"][0, :, 0], torch.cos(run.records["time"][0]), atol=1e-8)


def _counting_circuit():
    return Circuit(
        {"osc": Oscillator(), "count": CrossingCounter()}, wires=["osc.q -> count.u"], constants={"osc.f": 0.0}
    )


def test_events_are_logged_with_interpolated_times():
    circuit = _counting_circuit()
    run = Simulator(circuit, dt=0.01, record=["count.count"], every=100, progress=False).run(
        circuit.initial_state(3), 20.0
    )
    ev = run.events["count.up"]
    # q = cos t crosses zero upwards at t = 3pi/2 + 2k pi
    expected = [1.5 * math.pi, 3.5 * math.pi, 5.5 * math.pi]
    assert len(ev) == 3 * len(expected)
    np.testing.assert_allclose(ev.of(1).time, expected, atol=1e-4)
    np.testing.assert_allclose(ev.of(2).values[:, 0], [1, 2, 3])
    assert float(run.records["count", "count"][0, -1, 0]) == 3


def test_streamed_run_loads_back_and_resumes_exactly(tmp_path):
    circuit = _counting_circuit()
    sim = Simulator(circuit, dt=0.01, record=["osc.q", "count.count"], every=7, chunk=20, progress=False)
    whole = sim.run(circuit.initial_state(2), 14.0, out_dir=tmp_path / "whole")
    first = sim.run(circuit.initial_state(2), 7.0, out_dir=tmp_path / "a")
    loaded = Run.load(tmp_path / "a")
    assert loaded.complete and loaded.t == pytest.approx(7.0)
    second = sim.run(loaded.state, 7.0, t0=loaded.t, out_dir=tmp_path / "b")
    # the resumed run's first sample repeats the first run's last one
    joined = torch.cat([first.records["osc", "q"], second.records["osc", "q"][:, 1:]], dim=1)
    assert torch.equal(joined, whole.records["osc", "q"])
    np.testing.assert_allclose(
        torch.cat([first.events["count.up"].time, second.events["count.up"].time]), whole.events["count.up"].time
    )
    reloaded = Run.load(tmp_path / "whole")
    assert torch.equal(reloaded.records["osc", "q"], whole.records["osc", "q"])


def test_select_takes_part_of_a_batch_as_a_run():
    omega = torch.tensor([1.0, 2.0, 3.0], dtype=torch.float64)
    circuit = Circuit(
        {"osc": Oscillator(omega=omega), "count": CrossingCounter()},
        wires=["osc.q -> count.u"],
        constants={"osc.f": 0.0},
    )
    run = Simulator(circuit, dt=0.01, record=["osc.q"], every=10, progress=False).run(circuit.initial_state(3), 10.0)
    part = run.select(1, 3)
    assert torch.equal(part.records["osc", "q"], run.records["osc", "q"][1:])
    assert torch.equal(part.state["osc", "q"], run.state["osc", "q"][1:])
    whole = run.events["count.up"]
    assert set(part.events["count.up"].batch.tolist()) == {0, 1}
    for b in (0, 1):  # renumbered from the start of the part
        assert torch.equal(part.events["count.up"].of(b).time, whole.of(b + 1).time)
    assert len(part.events["count.up"]) < len(whole)
    with pytest.raises(ValueError, match="start < stop"):
        run.select(2, 2)


@pytest.mark.parametrize("stepping", ["eager", "loop"])
def test_nonfinite_state_stops_the_run_and_keeps_the_records(tmp_path, stepping):
    circuit = Circuit({"boom": Exploder(), "osc": Oscillator()}, constants={"osc.f": 0.0})
    sim = Simulator(circuit, dt=0.01, record=["osc.q"], every=5, chunk=5, progress=False, stepping=stepping)
    with pytest.raises(SimulationError, match=r"boom\.y.*batch element\(s\) \[0, 1\]") as info:
        sim.run(circuit.initial_state(2), 3.0, out_dir=tmp_path / "run")
    saved = Run.load(tmp_path / "run")
    assert not saved.complete
    # y = 1/(1 - t) blows up at t = 1; RK4 overflows a little after
    assert 0.95 <= saved.t < 1.2
    assert saved.records.shape[1] == info.value.run.records.shape[1] == saved.steps // 5 + 1
    assert torch.isfinite(saved.state["boom", "y"]).all()


def test_run_folder_must_be_new(tmp_path):
    circuit = _oscillator_circuit()
    sim = Simulator(circuit, dt=0.1, progress=False)
    sim.run(circuit.initial_state(1), 1.0, out_dir=tmp_path / "r")
    with pytest.raises(FileExistsError):
        sim.run(circuit.initial_state(1), 1.0, out_dir=tmp_path / "r")


def test_float32_is_selectable():
    circuit = _oscillator_circuit()
    state = circuit.initial_state(1, dtype=torch.float32)
    run = Simulator(circuit, dt=0.01, record=["osc.q"], every=100, progress=False).run(state, 2.0)
    assert run.records["osc", "q"].dtype == torch.float32
    np.testing.assert_allclose(run.records["osc", "q"][0, -1, 0], math.cos(2.0), atol=1e-5)


@pytest.mark.slow
@pytest.mark.parametrize("mode, eager", [("unrolled", "eager"), ("compiled", "loop")])
def test_compiled_chunks_equal_eager_steps(mode, eager):
    """The stepping compiles, unrolled and looped (kept to a small circuit: compiling the
    paper's takes a minute or more); compiled kernels may round differently (fused
    multiply-adds), so agreement is to 1e-12, and the events are the same."""
    circuit = _three_counters()
    runs = [
        Simulator(circuit, dt=0.01, record=["osc.q"], every=40, chunk=40, stepping=s, progress=False).run(
            circuit.initial_state(3), 16.0
        )
        for s in (eager, mode)
    ]
    torch.testing.assert_close(runs[1].records["osc", "q"], runs[0].records["osc", "q"], rtol=0, atol=1e-12)
    assert torch.equal(runs[1].events["count.up"].batch, runs[0].events["count.up"].batch)
    torch.testing.assert_close(runs[1].events["count.up"].time, runs[0].events["count.up"].time, rtol=0, atol=1e-12)
    torch.testing.assert_close(runs[1].events["count.up"].time, runs[0].events["count.up"].time, rtol=0, atol=1e-12)


def _three_counters():
    omega = torch.tensor([1.0, 2.0, 7.0], dtype=torch.float64)
    return Circuit(
        {"osc": Oscillator(omega=omega), "count": CrossingCounter()},
        wires=["osc.q -> count.u"],
        constants={"osc.f": 0.0},
    )


def _assert_runs_identical(a: Run, b: Run) -> None:
    assert (a.state == b.state).all()
    for key in a.records.keys(True, True):
        assert torch.equal(a.records[key], b.records[key]), key
    assert a.events.keys() == b.events.keys()
    for name, ev in a.events.items():
        for field in ("batch", "time", "values"):
            assert torch.equal(torch.as_tensor(getattr(ev, field)), torch.as_tensor(getattr(b.events[name], field)))


@pytest.mark.parametrize("every, slots", [(50, 4), (1000, 1)])
def test_looped_chunks_equal_unrolled_chunks_bit_for_bit(every, slots):
    """advance_loop (a while_loop of single steps) gives the unrolled chunk's states, samples and
    events exactly; with 1 slot and 1000-step chunks the fast oscillator crosses zero more than
    once per chunk, so the overflowing chunks are stepped again unrolled and still nothing is lost."""
    circuit = _three_counters()
    runs = [
        Simulator(
            circuit, dt=0.01, record=["osc.q", "count.count"], every=every, chunk=every, progress=False, **kw
        ).run(circuit.initial_state(3), 30.0)
        for kw in ({}, {"stepping": "loop", "event_slots": slots})
    ]
    _assert_runs_identical(*runs)
    assert len(runs[0].events["count.up"].of(2)) == 33  # 7 / (2 pi) crossings per second, over 30 s
    assert runs[1].meta["stepping"] == "loop"


def test_event_slots_must_be_positive():
    with pytest.raises(ValueError, match="event_slots"):
        Simulator(_three_counters(), dt=0.01, stepping="loop", event_slots=0)
