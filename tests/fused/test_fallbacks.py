"""Every fallback of the stepping works or says why: a step that cannot be fused runs on
inductor's compiled loop, one that torch.compile fails on runs eagerly, each with one warning
naming the reason, and the run's records are those of eager stepping. Each failure is forced."""

from __future__ import annotations

import contextlib
import warnings

import pytest
import torch

from bodies.massspring import MassSpring
from neurobody import Circuit, Simulator
from neurobody.body import HeldBody
from neurobody.fused import FusionError
from tests.helpers import Matsuoka, arm, assert_runs_close

RECORD = ["matsuoka.y", "body.pos"]


def _circuit() -> Circuit:
    """A Matsuoka pair on the mass-spring: a constant coupling matrix, no discrete state."""
    return Circuit(
        {"matsuoka": Matsuoka(2), "body": MassSpring(2)},
        ["matsuoka.y -> body.command", "body.length -> matsuoka.feedback"],
    )


def _run(circuit: Circuit, stepping, duration: float = 2.0, **kw):
    sim = Simulator(circuit, 0.01, record=RECORD, every=10, chunk=20, stepping=stepping, **kw)
    return sim.run(circuit.initial_state(2), duration, progress=False)


@pytest.fixture
def no_fusion(monkeypatch):
    """Every fused step refused, as an operation the fusion cannot lower would."""

    def refuse(self, *args, **kwargs):
        raise FusionError("the fused step does not support the operation aten.forced.default")

    monkeypatch.setattr("neurobody.strategies.FusedStepper.__init__", refuse)


@pytest.fixture
def no_inductor(monkeypatch):
    """torch.compile's functions failing at their first call, from torch's internals."""

    def compile(fn, **kwargs):
        def failing(*args):
            raise torch._dynamo.exc.UncapturedHigherOrderOpError("forced: aliasing during higher order op tracing")

        return failing

    monkeypatch.setattr(torch, "compile", compile)


def test_unfusable_and_uncompilable_falls_back_to_eager(no_fusion, no_inductor):
    circuit = _circuit()
    with pytest.warns(UserWarning) as caught:
        run = _run(circuit, "fused")
    messages = [str(w.message) for w in caught if "stepping" in str(w.message)]
    assert len(messages) == 2, messages
    assert "aten.forced.default; stepping compiled instead" in messages[0]
    assert "torch.compile failed" in messages[1] and "stepping loop instead" in messages[1]
    assert run.meta["stepping"] == "loop"  # the run says what ran, and how it got there
    assert [f.split(":")[0] for f in run.meta["fallbacks"]] == ["fused -> compiled", "compiled -> loop"]
    assert_runs_close(_run(circuit, "loop"), run, atol=0)


@pytest.mark.parametrize("mode, slower", [("unrolled", "eager"), ("compiled", "loop")])
def test_a_failing_torch_compile_steps_eagerly(no_inductor, mode, slower):
    circuit = _circuit()
    with pytest.warns(UserWarning, match=f"torch.compile failed on this circuit.*stepping {slower} instead"):
        run = _run(circuit, mode)
    assert run.meta["stepping"] == slower
    assert_runs_close(_run(circuit, slower), run, atol=0)


def test_the_co_simulation_falls_back_down_to_eager(no_fusion, no_inductor):
    runs = []
    for stepping in ("fused", "eager"):
        body = arm(batch=2)
        circuit = Circuit(
            {"matsuoka": Matsuoka(4), "body": HeldBody.like(body)},
            ["matsuoka.y -> body.command", "body.length -> matsuoka.feedback"],
        )
        sim = Simulator(circuit, 0.01, record=["matsuoka.y"], every=10, control_steps=2, body=body, stepping=stepping)
        with pytest.warns(UserWarning) if stepping == "fused" else contextlib.nullcontext():
            runs.append(sim.run(circuit.initial_state(2), 1.0, progress=False))
        body.close()
    assert_runs_close(runs[1], runs[0], atol=0)


@pytest.mark.slow
def test_a_circuit_without_discrete_state_compiles_in_a_loop():
    """The compiled loop once refused a circuit whose discrete state is empty (returned as it
    came, an alias that torch.while_loop rejects). Compiling leaves torch's dynamo settings as
    they were (the simulator raises its recompile limits for its own calls only)."""
    circuit = _circuit()
    limits = (torch._dynamo.config.recompile_limit, torch._dynamo.config.accumulated_recompile_limit)
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=".*stepping")
        run = _run(circuit, "compiled")
    assert run.meta["stepping"] == "compiled"
    assert (torch._dynamo.config.recompile_limit, torch._dynamo.config.accumulated_recompile_limit) == limits
    assert_runs_close(_run(circuit, "loop"), run, atol=1e-12)
