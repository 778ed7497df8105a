"""Lanes of systems in the fused step (:mod:`neurobody.fused.lanes`): with libm's scalar functions
called lane by lane (``$NEUROBODY_FUSED_LIBMVEC=0``), a batch computed four float64 (eight
float32) systems at a time equals its systems run alone, one lane-less system per call, to the
bit, whatever the last lane's remainder (a batch of 1 in a lane of 4, 3, 5, 9), with the paper's
events (the CPG phase) and threshold crossings at different steps of one lane; with glibc's vector
libm (the default where it is there) a system alone runs in a lane of 4, and a batch equals it to
the bit too."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from neurobody import Circuit, Simulator
from neurobody.architectures import PaperConfig
from neurobody.experiments.massspring import massspring_circuit
from neurobody.fused import compiler
from neurobody.fused.lanes import lanes_for, preamble, vector_libm
from tests.helpers import CrossingCounter, Oscillator

pytestmark = [
    pytest.mark.skipif(compiler() is None, reason="the fused step needs a C++ compiler"),
    pytest.mark.filterwarnings("error:.*; stepping compiled instead"),
    # on one pytest-xdist worker, one test after another: the systems run ``alone`` once
    pytest.mark.xdist_group("lanes"),
]

PHASES = torch.linspace(-3, 3, 27, dtype=torch.float64).reshape(9, 3)
LEARNING = torch.tensor([0.0, 1.0, 1.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0])
RECORD = ["performance.E", "controller.mu", "body.pos", "plasticity.w", "phase.phi"]


def _run(circuit: Circuit, batch: int, lanes: int, mp: pytest.MonkeyPatch, dtype=torch.float64, libmvec="0", **kw):
    """20 s of ``circuit`` fused, ``lanes`` systems at a time (``$NEUROBODY_FUSED_LANES``), with
    glibc's vector libm or not (``$NEUROBODY_FUSED_LIBMVEC``)."""
    mp.setenv("NEUROBODY_FUSED_LANES", str(lanes))
    mp.setenv("NEUROBODY_FUSED_LIBMVEC", libmvec)
    sim = Simulator(circuit, 0.02, stepping="fused", progress=False, **kw)
    run = sim.run(circuit.initial_state(batch, dtype=dtype), 20.0)
    assert run.meta["stepping"] == "fused" and sim.strategy.fused.lanes == lanes
    return run


def _paper(batch: int, lanes: int, mp: pytest.MonkeyPatch, alone: int | None = None, libmvec: str = "0"):
    """The paper's first ``batch`` systems (learning per system), or system ``alone`` by itself."""
    learning = LEARNING[:batch] if alone is None else float(LEARNING[alone])
    config = PaperConfig(learning=learning, dt=0.02)
    circuit = massspring_circuit(config, initial_phase=PHASES[:batch] if alone is None else PHASES[alone : alone + 1])
    return _run(circuit, batch, lanes, mp, libmvec=libmvec, record=RECORD, every=25, chunk=100)


def _assert_system_is(run, i: int, alone) -> None:
    """System ``i`` of ``run`` equals the run of it alone: records, state and events, to the bit."""
    for key in alone.records.keys(True, True):
        assert torch.equal(run.records[key][i : i + 1], alone.records[key]), key
    for key in alone.state.keys(True, True):
        assert torch.equal(run.state[key][i : i + 1], alone.state[key]), key
    assert run.events.keys() == alone.events.keys()
    for name, events in alone.events.items():
        mine = run.events[name].of(i)
        assert len(mine.time) == len(events.time), name
        for field in ("time", "values"):
            assert np.array_equal(np.asarray(getattr(mine, field)), np.asarray(getattr(events, field))), name


@pytest.fixture(scope="module")
def alone():
    """Each of the 9 paper systems run alone (a batch of 1: the scalar code, libm's scalar functions)."""
    with pytest.MonkeyPatch.context() as mp:
        return [_paper(1, 1, mp, alone=i) for i in range(len(PHASES))]


@pytest.mark.parametrize("batch, lanes", [(1, 4), (3, 4), (5, 4), (9, 4), (9, 2)])
def test_a_batch_in_lanes_equals_its_systems_alone(alone, batch, lanes, monkeypatch):
    run = _paper(batch, lanes, monkeypatch)
    assert len(run.events["phase.phase"].time) >= 2 * batch  # CPG 1 crosses about every 8.1 s
    for i in range(batch):
        _assert_system_is(run, i, alone[i])


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_events_at_different_steps_of_one_lane(dtype, monkeypatch):
    """Five oscillators of different frequencies (a lane of 4 and one of 1 in float64, one lane of
    8 with 3 past the batch in float32): each counts its own upward crossings, at its own steps,
    as when it runs alone."""
    omega = torch.tensor([1.0, 2.3, 3.1, 0.7, 5.0])

    def circuit(w):
        blocks = {"osc": Oscillator(omega=w), "count": CrossingCounter()}
        return Circuit(blocks, ["osc.q -> count.u"], constants={"osc.f": 0.0})

    record = {"record": ["osc.q", "count.count"], "every": 10}
    batch = _run(circuit(omega), 5, lanes_for(dtype, 5), monkeypatch, dtype, **record)
    firsts = [float(batch.events["count.up"].of(i).time[0]) for i in range(5)]
    assert len(set(firsts)) == 5
    for i in range(5):
        _assert_system_is(batch, i, _run(circuit(omega[i : i + 1]), 1, 1, monkeypatch, dtype, **record))


def test_lanes_are_a_power_of_two(monkeypatch):
    monkeypatch.setenv("NEUROBODY_FUSED_LIBMVEC", "0")
    assert [lanes_for(torch.float64, 8), lanes_for(torch.float32, 8), lanes_for(torch.float64, 1)] == [4, 8, 1]
    # with the vector libm a float64 system alone runs in a lane of 4 (float32 never calls it)
    monkeypatch.setenv("NEUROBODY_FUSED_LIBMVEC", "1")
    assert [lanes_for(torch.float64, 1), lanes_for(torch.float32, 1)] == [4, 1]
    monkeypatch.setenv("NEUROBODY_FUSED_LIBMVEC", "yes")
    with pytest.raises(ValueError, match="NEUROBODY_FUSED_LIBMVEC must be 0 or 1"):
        lanes_for(torch.float64, 1)
    with pytest.raises(ValueError, match="power of two"):
        preamble(3)


@pytest.mark.skipif(not vector_libm(), reason="glibc's AVX2 libmvec is not on this machine")
def test_the_vector_libm_keeps_a_batch_equal_to_its_systems_alone(alone, monkeypatch):
    """With glibc's vector libm (the default here) a system alone runs in a lane of 4 too: a batch
    of 5 still equals its systems alone, to the bit, with numbers that are not libm's."""
    run = _paper(5, 4, monkeypatch, libmvec="")
    assert run.meta["stepping"] == "fused"
    for i in range(5):
        _assert_system_is(run, i, _paper(1, 4, monkeypatch, alone=i, libmvec=""))
    assert not torch.equal(run.records["performance", "E"][:1], alone[0].records["performance", "E"])
