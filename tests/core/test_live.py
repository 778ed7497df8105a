"""A live run (:class:`~neurobody.live.LiveRun`): its state equals a run's over the same steps bit
for bit, however the steps are split into calls; it reads the ports asked for, keeps its last
finite state, steps eagerly where the fused step cannot, and reads a circuit tensor replaced
between calls from its new address."""

from __future__ import annotations

import pytest
import torch

from neurobody import Circuit, LiveRun, SimulationError, Simulator
from neurobody.body import HeldBody
from tests.helpers import CrossingCounter, Exploder, Oscillator, Spring

DT = 0.01


def _circuit(omega=(1.0, 1.7, 2.3)) -> Circuit:
    """Three oscillators and an upward-crossing counter (a discrete update with events)."""
    return Circuit(
        {"osc": Oscillator(omega=torch.tensor(omega, dtype=torch.float64)), "count": CrossingCounter()},
        wires=["osc.q -> count.u"],
        constants={"osc.f": 0.0},
    )


def _final(sim: Simulator, state, steps: int, t0: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
    return sim.pack(sim.run(state, steps * DT, t0=t0, progress=False).state)


@pytest.mark.parametrize("stepping", ["fused", "eager"])
def test_a_live_run_split_into_calls_reaches_the_runs_state(stepping):
    circuit = _circuit()
    sim = Simulator(circuit, DT, every=50, chunk=200, stepping=stepping, progress=False)
    state = circuit.initial_state(3)
    live = LiveRun(sim, state, t0=0.25, read=["osc.q", "count.count"])
    for n in (37, 100, 263, 600):
        values = live.advance(n)
    assert live.stepping == stepping and live.steps == 1000 and live.t == 0.25 + 1000 * DT
    yc, yd = _final(sim, state, 1000, t0=0.25)
    if stepping == "fused":
        assert torch.equal(live.yc, yc) and torch.equal(live.yd, yd)
    else:  # the run's eager chunks add their steps to the chunk's start time
        torch.testing.assert_close(live.yc, yc, rtol=0, atol=1e-12)
        assert torch.equal(live.yd, yd)
    assert values.keys() == {"osc.q", "count.count"}
    torch.testing.assert_close(values["osc.q"], live.state["osc", "q"], rtol=0, atol=0)
    assert float(values["count.count"].min()) >= 1  # every oscillator crossed upwards
    assert live.advance(0)["osc.q"].shape == (3, 1)


def test_the_state_can_be_set_between_calls_and_the_values_are_copies():
    circuit = _circuit()
    sim = Simulator(circuit, DT, stepping="fused", progress=False)
    live = LiveRun(sim, circuit.initial_state(3), read=["osc.q"])
    first = live.advance(10)["osc.q"]
    kept = first.clone()
    live.advance(10)
    live.advance(10)  # the fused step's buffers have been reused by now
    assert torch.equal(first, kept)
    moved = live.state
    moved["osc", "q"] = moved["osc", "q"] * 0.5
    live.state = moved
    yc, yd = _final(sim, moved, 20, t0=live.t)
    t0 = live.t
    live.advance(20)
    assert live.t == t0 + 20 * DT
    torch.testing.assert_close(live.yc, yc, rtol=0, atol=1e-15)
    with pytest.raises(ValueError, match="one floating dtype"):
        live.state = moved.apply(lambda x: x.to(torch.float32)).update({"count": moved["count"]})


def test_a_replaced_circuit_tensor_is_read_from_its_new_address():
    circuit = _circuit()
    sim = Simulator(circuit, DT, stepping="fused", progress=False)
    state = circuit.initial_state(3)
    live = LiveRun(sim, state)
    live.advance(5)
    first = sim.run(state, 5 * DT, progress=False).state
    osc = circuit.blocks["osc"]
    table = "_buffers" if "omega" in osc._buffers else "_parameters"
    old = getattr(osc, table)["omega"]
    getattr(osc, table)["omega"] = old.detach() * 2.0  # a new tensor of the same shape and dtype
    live.advance(300)
    fresh = Simulator(circuit, DT, stepping="fused", progress=False)
    yc, _ = sim.pack(fresh.run(first, 300 * DT, t0=5 * DT).state)
    getattr(osc, table)["omega"] = old
    yc_old, _ = _final(sim, state, 305)
    assert not torch.allclose(yc, yc_old)  # the new values change the dynamics
    assert torch.equal(live.yc, yc)


def test_a_non_finite_state_is_named_and_the_last_finite_state_kept():
    circuit = Circuit({"boom": Exploder()})
    sim = Simulator(circuit, DT, stepping="fused", progress=False)
    live = LiveRun(sim, circuit.initial_state(2))
    live.advance(50)
    before = live.yc.clone()
    with pytest.raises(
        SimulationError, match=r"state boom\.y for batch element\(s\) \[0, 1\].*keeps its state at t=0\.5"
    ):
        live.advance(100)
    assert live.steps == 50 and torch.equal(live.yc, before)
    live.advance(100, strict=False)  # as an environment steps on
    assert live.steps == 150 and not bool(torch.isfinite(live.yc).all())


def test_a_circuit_requiring_a_gradient_steps_eagerly_with_its_gradient():
    osc = Spring(1.3)
    circuit = Circuit({"osc": osc})
    sim = Simulator(circuit, DT, stepping="fused", progress=False)
    live = LiveRun(sim, circuit.initial_state(1), read=["osc.q"])
    with pytest.warns(UserWarning, match="require.* a gradient.*stepping loop instead"):
        q = live.advance(100)["osc.q"]
    assert live.stepping == "loop"
    q.sum().backward()
    # q = cos(omega t): dq/domega = -t sin(omega t), to RK4's error at t = 1
    torch.testing.assert_close(osc.omega.grad, -torch.sin(torch.tensor(1.3, dtype=torch.float64)), atol=1e-8, rtol=0)


def test_bad_arguments_are_named():
    circuit = _circuit()
    sim = Simulator(circuit, DT, progress=False)
    state = circuit.initial_state(3)
    with pytest.raises(KeyError, match="no state or output 'nope'"):
        LiveRun(sim, state, read=["osc.nope"])
    with pytest.raises(ValueError, match="t0 must be finite"):
        LiveRun(sim, state, t0=float("nan"))
    with pytest.raises(ValueError, match="steps must be >= 0"):
        LiveRun(sim, state).advance(-1)
    held = Circuit({"body": HeldBody(2, 1)}, disconnected=["body.command"])

    class Body:
        batch_size, n_muscles = 1, 2

    cosim = Simulator(held, DT, body=Body(), control_steps=1, progress=False)
    with pytest.raises(ValueError, match="a live run steps the circuit alone.*use Simulator.run"):
        LiveRun(cosim, held.initial_state(1))


def test_a_copy_goes_on_by_itself():
    circuit = _circuit()
    sim = Simulator(circuit, DT, stepping="fused", progress=False)
    live = LiveRun(sim, circuit.initial_state(3), t0=1.0, read=["osc.q"])
    live.advance(40)
    branch = live.copy()
    assert (branch.t, branch.steps) == (live.t, 40)
    branch.yc = branch.yc * 1.01
    same = live.copy()
    for run in (live, branch, same):
        run.advance(70)
    assert torch.equal(same.yc, live.yc) and torch.equal(same.yd, live.yd)
    assert not torch.equal(branch.yc, live.yc)


def test_a_state_replaced_in_part_between_calls_steps_on():
    """yc replaced while yd lives in the fused step's buffers, and yc and yd from two different
    calls (one in each of its buffers): the call writes where neither is, or copies them."""
    circuit = _circuit()
    sim = Simulator(circuit, DT, stepping="fused", progress=False)
    live = LiveRun(sim, circuit.initial_state(3))
    live.advance(10)
    live.yc = live.yc * 1.0  # a new tensor; yd is still the last call's
    start = live.state
    live.advance(10)
    yc, yd = _final(sim, start, 10, t0=10 * DT)
    assert torch.equal(live.yc, yc) and torch.equal(live.yd, yd)
    older = live.yd
    live.advance(10)
    live.yd = older  # yc in one buffer, yd in the other
    start = live.state
    live.advance(10)
    yc, yd = _final(sim, start, 10, t0=30 * DT)
    assert torch.equal(live.yc, yc) and torch.equal(live.yd, yd)
