"""The co-simulation inside the fused loop: with a MuJoCo body's native backend, one call
of the fused step runs many control steps, the physics between the neural steps included. It
gives the numbers of a control step per call bit for bit (events, a damage schedule, events that
overflow their slots), stops with the body's error where the body diverges, and the native
backend observes as the NumPy code of the other backends does."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from bodies.mujoco import BodyUnstableError, MujocoBody, MuscleDamage
from neurobody import Simulator
from neurobody.architectures import PaperConfig, paper_circuit
from neurobody.blocks.constants import PERIOD
from neurobody.body import ExternalBody, HeldBody
from neurobody.recording import Run
from tests.helpers import ARM, arm

TAU = 0.2
KEYS = ["performance.E", "controller.mu", "cpg.x", "body.length", "body.com_pos", "plasticity.weights"]


class Separate(ExternalBody):
    """``body`` without its C entry points: the simulator advances it between fused calls of a
    control step each (the path of any external body)."""

    def __init__(self, body: MujocoBody):
        self.body = body
        self.n_muscles, self.com_dim, self.batch_size = body.n_muscles, body.com_dim, body.batch_size

    def reset(self) -> None:
        self.body.reset()

    def observe(self):
        return self.body.observe()

    def advance(self, command, duration):
        self.body.advance(command, duration)


def closed_loop(body: ExternalBody, every: int = 10, samples: int = 5, event_slots: int = 4) -> Simulator:
    batch = body.batch_size
    cfg = PaperConfig(
        performance="speed",
        tau=TAU,
        period=PERIOD * TAU,
        speed_scale=50.0,
        learning=torch.tensor([0.0, 1.0] * (batch // 2), dtype=torch.float64),
    )
    gen = torch.Generator().manual_seed(1)
    phases = (2 * torch.rand(batch, body.n_muscles, generator=gen, dtype=torch.float64) - 1) * math.pi
    circuit = paper_circuit(HeldBody.like(body), cfg, initial_phase=phases)
    return Simulator(
        circuit,
        0.01,
        record=KEYS,
        every=every,
        chunk=samples * every,
        control_steps=2,
        body=body,
        progress=False,
        stepping="fused",
        event_slots=event_slots,
    )


def run_both(make, duration: float, **kwargs) -> tuple[Run, Run, Simulator]:
    """The same closed loop in one call per ``samples`` samples (5) and in one call per control step."""
    together = closed_loop(make(), **kwargs)
    apart = closed_loop(Separate(make()), **kwargs)
    return (
        together.run(together.circuit.initial_state(together.body.batch_size), duration),
        apart.run(apart.circuit.initial_state(apart.body.batch_size), duration),
        together,
    )


def assert_same(a: Run, b: Run) -> None:
    for key in list(a.records.keys(True, True)):
        torch.testing.assert_close(a.records[key], b.records[key], rtol=0, atol=0, msg=str(key))
    for name in set(a.events) | set(b.events):
        for field in ("batch", "time", "values"):
            torch.testing.assert_close(getattr(a.events[name], field), getattr(b.events[name], field), rtol=0, atol=0)


def test_native_backend_observes_as_the_numpy_code():
    native, numpy = arm(3, backend="native"), arm(3, backend="loop")
    gen = torch.Generator().manual_seed(0)
    for _ in range(20):
        command = torch.randn(3, 4, generator=gen, dtype=torch.float64)
        native.advance(command, 0.02)
        numpy.advance(command, 0.02)
    state = native.get_state()
    numpy.set_state(state)  # the same physical state: only the reading differs
    for key, value in native.observe().items():
        torch.testing.assert_close(value, numpy.observe()[key], rtol=0, atol=0, msg=key)
    # the Ib signal as the actuator force
    force_native, force_numpy = arm(1, backend="native", ib="force"), arm(1, backend="loop", ib="force")
    force_native.advance(torch.ones(1, 4, dtype=torch.float64), 0.1)
    force_numpy.set_state(force_native.get_state())
    torch.testing.assert_close(force_native.observe()["ib"], force_numpy.observe()["ib"], rtol=0, atol=0)


def test_fused_cosimulation_equals_a_control_step_per_call(monkeypatch):
    def no_python_stepping(self, command, duration):
        raise AssertionError("the fused co-simulation advanced the body from Python")

    together = closed_loop(arm())
    monkeypatch.setattr(MujocoBody, "advance", no_python_stepping)
    fast = together.run(together.circuit.initial_state(2), 3.0)
    monkeypatch.undo()
    apart = closed_loop(Separate(arm()))
    slow = apart.run(apart.circuit.initial_state(2), 3.0)
    assert_same(fast, slow)
    assert {"phase.phase", "controller.enter", "controller.exit"} <= set(fast.events)
    np.testing.assert_array_equal(together.body.get_state(), apart.body.body.get_state())
    assert together.body.time == pytest.approx(3.0)
    assert float(fast.records["body", "length"].std()) > 1e-3  # the arm moved


def test_fused_cosimulation_takes_a_damage_at_its_physics_step():
    # 0.513 s: physics step 257, inside the control step from 0.50 to 0.52 s
    damage = [MuscleDamage(0.513, ("shoulder",), 0.3)]
    fast, slow, sim = run_both(lambda: arm().set_damage(damage), 1.5)
    assert_same(fast, slow)
    assert sim.body.strength().tolist() == [0.3, 0.3, 1.0, 1.0]


def test_events_that_overflow_their_slots_are_stepped_again():
    # one slot per kind and call of one sample every 4 s: the reference CPG crosses zero two or
    # three times in a call (its period is 1.62 s)
    fast, slow, sim = run_both(arm, 8.0, every=400, samples=1, event_slots=1)
    assert sim.strategy.separate_until > 0  # some call overflowed and was stepped a control step at a time
    assert_same(fast, slow)


def test_a_diverging_body_stops_the_fused_cosimulation_with_its_error(tmp_path):
    body = MujocoBody(ARM, ["shoulder", "elbow"], batch_size=2, stiffness_scale=1e9, damping=0.0)
    sim = closed_loop(body)
    with pytest.raises(BodyUnstableError, match="diverged"):
        sim.run(sim.circuit.initial_state(2), 2.0, out_dir=tmp_path / "run")
    saved = Run.load(tmp_path / "run")
    assert not saved.complete
    assert torch.isfinite(saved.records["cpg", "x"]).all()
