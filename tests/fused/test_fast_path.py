"""The fused stepper (``Simulator(stepping="fused")``, the recipes' default): the paper's circuit and
a tutorial's user-defined circuit equal eager stepping, events are neither lost nor duplicated
across chunks. Each circuit compiles once (a few seconds: the generated C++ of one step); the
operations beyond the paper's are in ``tests/fused/test_generality.py``."""

from __future__ import annotations

import pytest
import torch

from bodies.massspring import MassSpring
from neurobody import Block, Circuit, Event, Port, Simulator
from neurobody.architectures import PaperConfig, paper_circuit, paper_wires
from neurobody.block import register_parameters
from neurobody.experiments.massspring import massspring_circuit
from neurobody.fused import compiler
from neurobody.strategies import SteppingStrategy
from tests.helpers import ROOT, Oscillator, assert_runs_close, python_blocks

pytestmark = [
    pytest.mark.skipif(compiler() is None, reason="the fused step needs a C++ compiler"),
    # a step the fusion refuses would fall back to inductor with this warning: here, a failure
    pytest.mark.filterwarnings("error:.*; stepping compiled instead"),
]

TUTORIAL = ROOT / "docs" / "tutorial_custom_block.md"


def _runs(circuit: Circuit, batch: int, duration: float, dt: float, record: list[str], **kw):
    """The same run stepped eagerly (looped chunks) and fused."""
    return [
        Simulator(circuit, dt, record=record, progress=False, stepping=c, **kw).run(
            circuit.initial_state(batch), duration
        )
        for c in ("eager", "fused")
    ]


def test_fused_paper_circuit_equals_eager_stepping():
    """Basic and learning systems in one batch (a per-system parameter), recorded every 50 steps."""
    phases = torch.tensor([[0.0, 2.0, -2.0], [0.0, -2.5, 1.0], [0.0, 0.3, 0.2]], dtype=torch.float64)
    circuit = massspring_circuit(PaperConfig(learning=torch.tensor([0.0, 1.0, 1.0]), dt=0.02), initial_phase=phases)
    record = ["performance.E", "controller.mu", "body.pos", "plasticity.w", "phase.phi"]
    eager, fused = _runs(circuit, 3, 12.0, 0.02, record, every=50, chunk=50)
    assert len(eager.events["phase.phase"]) >= 3  # CPG 1 crosses about every 8.1 s
    assert_runs_close(eager, fused)
    assert fused.meta["stepping"] == "fused"


def test_fused_samples_inside_a_call_equal_one_sample_per_call():
    """A fused chunk of several samples (chunk 200 = 4 samples of every 50 steps) records what
    eager stepping with one sample per chunk records, with a last chunk cut short (615 steps:
    200, 200, 200, 15, the last 15 steps unsampled), and a run continued from a step that is not
    a chunk's end (skip)."""
    phases = torch.tensor([[0.0, 2.0, -2.0], [0.0, -2.5, 1.0]], dtype=torch.float64)
    circuit = massspring_circuit(PaperConfig(learning=torch.tensor([0.0, 1.0]), dt=0.02), initial_phase=phases)
    record = ["performance.E", "controller.mu", "plasticity.w", "phase.phi"]
    eager = Simulator(circuit, 0.02, record=record, every=50, chunk=50, progress=False)
    fused = Simulator(circuit, 0.02, record=record, every=50, chunk=200, progress=False, stepping="fused")
    assert fused.chunk == 200 and eager.chunk == 50
    state = circuit.initial_state(2)
    want, got = (sim.run(state, 12.3) for sim in (eager, fused))
    assert got.records.shape[-1] == want.records.shape[-1] == 13  # samples at 0, 50, ..., 600
    assert_runs_close(want, got)
    # on from step 615 (15 steps after a sample): the next call's first sample comes 35 steps in
    more = [sim.run(run.state, 5.0, t0=run.t) for sim, run in ((eager, want), (fused, got))]
    assert_runs_close(*more)


def test_fused_numbers_do_not_depend_on_what_is_recorded():
    """A fused run recording one port or more gives the same numbers to the bit (a replay records
    other ports than its exploration, and must equal it); taking its samples inside calls (chunk
    400 instead of 20) moves them by rounding only (a chunk's start time is rounded anew)."""
    phases = torch.tensor([[0.0, 2.0, -2.0], [0.0, -2.5, 1.0]], dtype=torch.float64)
    circuit = massspring_circuit(PaperConfig(learning=torch.tensor([0.0, 1.0]), dt=0.02), initial_phase=phases)

    def run(record, chunk):
        sim = Simulator(circuit, 0.02, record=record, every=20, chunk=chunk, progress=False, stepping="fused")
        return sim.run(circuit.initial_state(2), 12.0)

    few = run(["performance.E"], 20)
    more = run(["performance.E", "plasticity.w", "phase.phi", "body.pos"], 20)
    assert torch.equal(more.records["performance", "E"], few.records["performance", "E"])
    for key in few.state.keys(True, True):
        assert torch.equal(more.state[key], few.state[key]), key
    inside = run(["performance.E"], 400)
    torch.testing.assert_close(inside.records, few.records, rtol=0, atol=1e-12)
    torch.testing.assert_close(inside.state, few.state, rtol=0, atol=1e-12)


def test_fused_threads_split_the_systems_bit_for_bit():
    """Simulator(threads=k) splits the fused loop's systems over k threads (by default torch's
    intra-op threads): the same numbers to the bit as one thread (each system's arithmetic is its
    own), with 5 systems over 1, 2, 3 (and 2 through torch.set_num_threads), in calls of 400
    steps (enough work for 3 threads: a call starts a thread per MIN_WORK_PER_THREAD statements)."""
    phases = torch.linspace(-3, 3, 15, dtype=torch.float64).reshape(5, 3)
    config = PaperConfig(learning=torch.tensor([0.0, 1.0, 0.0, 1.0, 1.0]), dt=0.02)
    circuit = massspring_circuit(config, initial_phase=phases)
    record = ["performance.E", "plasticity.w", "phase.phi"]

    def run(threads):
        sim = Simulator(
            circuit, 0.02, record=record, every=25, chunk=400, progress=False, stepping="fused", threads=threads
        )
        return sim.run(circuit.initial_state(5), 10.0)

    runs = [run(k) for k in (1, 2, 3)]
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        runs.append(run(None))
    finally:
        torch.set_num_threads(before)
    for other in runs[1:]:
        assert_runs_close(runs[0], other, atol=0.0)


def _tutorial_namespace() -> dict:
    """The tutorial's imports and the blocks it defines (its code blocks that define classes)."""
    namespace: dict = {"__name__": "tutorial_custom_block"}
    blocks = python_blocks(TUTORIAL.read_text(encoding="utf-8"))
    for _, code in blocks[:1] + [b for b in blocks if "\nclass " in "\n" + b[1]]:
        exec(compile(code, str(TUTORIAL), "exec"), namespace)
    return namespace


def test_fused_tutorial_circuit_equals_eager_stepping():
    """The tutorial's own blocks (Hopf oscillators with a per-system coupling, a speed norm and its
    low-pass, a mix with a per-system weight, the lap counter) in the paper's circuit."""
    ns = _tutorial_namespace()
    config = PaperConfig(fixed_mu=0.0, learning=0.0)
    blocks = dict(paper_circuit(MassSpring(3), config).blocks)
    kappa = torch.tensor([0.0, 1.0, -3.0], dtype=torch.float64)
    blocks["cpg"] = ns["HopfCPG"](3, period=2.0, coupling=kappa, initial_phase=torch.tensor([[-0.3, 0.2, 0.7]]))
    blocks |= {"laps": ns["LapCounter"](), "speed": ns["Speed"](2), "avg": ns["LowPass"](1, tau=1.0)}
    blocks["mix"] = ns["Mix"](c=kappa)
    wires = paper_wires(config) + ["body.com_pos -> laps.pos", "body.com_vel -> speed.v", "speed.speed -> avg.u"]
    wires += ["speed.speed -> mix.a", "avg.y -> mix.b"]
    circuit = Circuit(blocks, wires, constants={"cpg.z": ns["Z_STABLE"], "plasticity.mu": 0.0})
    eager, fused = _runs(circuit, 3, 4.0, 0.01, ["laps.laps", "mix.out", "body.com_pos"], every=40, chunk=40)
    assert_runs_close(eager, fused)


class Ticker(Block):
    """An event every ``period`` steps (a discrete step counter), with the count as its value."""

    has_update = True

    def __init__(self, period: torch.Tensor) -> None:
        super().__init__()
        register_parameters(self, 1, period=period)
        self.state_ports = (Port("n", (1,), discrete=True),)
        self.output_ports = (Port("n", (1,), feedthrough=False),)

    def state_output(self, state):
        return {"n": state["n"]}

    def update(self, step):
        n = step.before["n"] + 1
        tick = torch.remainder(n, self.period)[:, 0] == 0
        return {"n": n}, {"tick": Event(tick, (step.t + step.dt).expand(n.shape[0]), n)}


@pytest.mark.parametrize("slots, chunk", [(5, 5), (2, 5), (10, 30), (9, 30)])
def test_fused_events_are_neither_lost_nor_duplicated(slots, chunk):
    """Chunks of 5 steps: system 0 has an event in every step (5 per chunk: all the slots, or more
    than 2 slots hold, when the chunk is stepped again eagerly), system 1 at each chunk's last step,
    system 2 every 7 steps, across chunk ends. Chunks of 30 steps (3 samples per call, slots per
    sample): 30 events of system 0 fill 3 x 10 slots, or overflow 3 x 9."""
    periods = torch.tensor([1.0, 5.0, 7.0], dtype=torch.float64)
    circuit = Circuit({"tick": Ticker(periods), "osc": Oscillator()}, constants={"osc.f": 0.0})
    eager, fused = _runs(circuit, 3, 0.6, 0.01, ["tick.n", "osc.q"], every=10, chunk=chunk, event_slots=slots)
    assert_runs_close(eager, fused)
    ticks = fused.events["tick.tick"]
    for b, period in enumerate(periods.tolist()):
        n = torch.as_tensor(ticks.of(b).values)[:, 0]
        assert n.tolist() == [period * k for k in range(1, int(60 // period) + 1)]


def test_a_long_fused_chunk_has_slots_for_its_length(monkeypatch):
    """A fused chunk of 5000 steps keeps event_slots events per 1000 steps (FUSED_SLOT_STEPS):
    an event every 400 steps (12 or 13 a chunk, over the 4 slots of a short chunk) is kept
    without stepping the chunk again eagerly."""
    circuit = Circuit({"tick": Ticker(torch.tensor([400.0])), "osc": Oscillator()}, constants={"osc.f": 0.0})
    sim = Simulator(circuit, 0.01, record=["tick.n"], every=10_000, chunk=5000, progress=False, stepping="fused")
    assert sim.chunk == 5000
    eager = []
    monkeypatch.setattr(SteppingStrategy, "advance", lambda *a, **k: eager.append(1) or pytest.fail("stepped eagerly"))
    run = sim.run(circuit.initial_state(1), 100.0)
    assert not eager
    assert torch.as_tensor(run.events["tick.tick"].values)[:, 0].tolist() == [400.0 * k for k in range(1, 26)]


def test_fused_float32_state():
    circuit = Circuit({"osc": Oscillator(omega=torch.tensor([1.0, 3.0]))}, constants={"osc.f": 0.0})
    state = circuit.initial_state(2, dtype=torch.float32)
    runs = [
        Simulator(circuit, 0.01, record=["osc.q"], every=50, stepping=c, progress=False).run(state, 2.0)
        for c in ("eager", "fused")
    ]
    assert runs[1].records["osc", "q"].dtype == torch.float32
    torch.testing.assert_close(runs[1].records["osc", "q"], runs[0].records["osc", "q"], rtol=0, atol=1e-5)
