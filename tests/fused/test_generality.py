"""Any user's circuit on the fused path: twelve small blocks of the kinds a user writes (coupling
matrices held as shared constants or per system, the common torch operations, a discrete
counter with events, a block without inputs, one with many outputs, an ``nn.Linear``) in one
circuit, fused against eager stepping on the mass-spring (float64 and float32) and on a MuJoCo
body. The circuit compiles once per body and dtype (three small C++ builds)."""

from __future__ import annotations

import warnings

import pytest
import torch
from torch import nn

from bodies.massspring import MassSpring
from neurobody import Block, Circuit, Port, Simulator
from neurobody.block import register_parameters
from neurobody.body import HeldBody
from neurobody.fused import FusedStepper, FusionError, compiler
from tests.helpers import CrossingCounter, Matsuoka, arm, assert_runs_close

pytestmark = pytest.mark.skipif(compiler() is None, reason="the fused step needs a C++ compiler")

BATCH = 3


class Kuramoto(Block):
    """Phase oscillators ``theta_i' = omega_i + sum_j K_ij sin(theta_j - theta_i)`` with a
    constant coupling matrix (``register_constant``, ``einsum``) and per-system frequencies; no
    inputs."""

    def __init__(self, n: int, omega: torch.Tensor) -> None:
        super().__init__()
        register_parameters(self, n, omega=omega)
        self.register_constant("K", 0.4 * torch.ones(n, n) - 0.4 * torch.eye(n))
        self.state_ports = (Port("theta", (n,)),)
        self.output_ports = (Port("theta", (n,), feedthrough=False), Port("x", (n,), feedthrough=False))

    def state_output(self, state):
        return {"theta": state["theta"], "x": torch.cos(state["theta"])}

    def derivative(self, state, inputs):
        theta = state["theta"]
        diff = torch.sin(theta[:, None, :] - theta[:, :, None])  # [B, i, j]
        return {"theta": self.omega + torch.einsum("ij,bij->bi", self.K, diff)}

    def initial_state(self, batch, dtype, device):
        n = self.K.shape[0]
        return {"theta": torch.arange(batch * n, dtype=dtype).reshape(batch, n) * 0.7}


class Mixer(Block):
    """A per-system mixing matrix ``[B, n, n]`` (``register_per_system``): ``v = M u`` (``bmm``)
    and ``w = M^T u`` (``@`` with a batch of matrices, and ``einsum``)."""

    def __init__(self, matrices: torch.Tensor) -> None:
        super().__init__()
        n = matrices.shape[-1]
        self.register_per_system("M", matrices)
        self.input_ports = (Port("u", (n,)),)
        self.output_ports = (Port("v", (n,)), Port("w", (n,)))

    def output(self, state, inputs):
        u = inputs["u"]
        w = (u[:, None, :] @ self.M)[:, 0] + torch.einsum("bji,bj->bi", self.M, u)
        return {"v": torch.bmm(self.M, u[:, :, None])[:, :, 0], "w": w}


class Permuter(Block):
    """Indexing with a constant permutation and ``gather`` with a constant index."""

    def __init__(self, n: int) -> None:
        super().__init__()
        self.register_constant("perm", torch.arange(n - 1, -1, -1))
        self.register_constant("shift", torch.roll(torch.arange(n), 1)[None])
        self.input_ports = (Port("u", (n,)),)
        self.output_ports = (Port("p", (n,)), Port("g", (n,)))

    def output(self, state, inputs):
        u = inputs["u"]
        return {"p": u[:, self.perm], "g": torch.gather(u, 1, self.shift.expand(u.shape[0], -1))}


class Polar(Block):
    """Three outputs from two inputs: ``atan2``, ``hypot`` and a norm over units."""

    def __init__(self, n: int) -> None:
        super().__init__()
        self.input_ports = (Port("a", (n,)), Port("b", (n,)))
        self.output_ports = (Port("angle", (n,)), Port("radius", (n,)), Port("norm", (1,)))

    def output(self, state, inputs):
        a, b = inputs["a"], inputs["b"]
        return {
            "angle": torch.atan2(a, b),
            "radius": torch.hypot(a, b),
            "norm": torch.linalg.vector_norm(a, dim=-1, keepdim=True),
        }


class Stats(Block):
    """Reductions over units: ``sum``, ``mean``, ``amax``, ``cumsum`` (four outputs)."""

    def __init__(self, n: int) -> None:
        super().__init__()
        self.input_ports = (Port("u", (n,)),)
        self.output_ports = (Port("total", (1,)), Port("mean", (1,)), Port("peak", (1,)), Port("running", (n,)))

    def output(self, state, inputs):
        u = inputs["u"]
        return {
            "total": u.sum(-1, keepdim=True),
            "mean": u.mean(-1, keepdim=True),
            "peak": u.amax(-1, keepdim=True),
            "running": torch.cumsum(u, dim=-1),
        }


class Leaky(Block):
    """A leaky integrator with a per-system time constant (``[B]``)."""

    def __init__(self, n: int, tau: torch.Tensor) -> None:
        super().__init__()
        register_parameters(self, n, tau=tau)
        self.state_ports = (Port("s", (n,)),)
        self.input_ports = (Port("u", (n,)),)
        self.output_ports = (Port("s", (n,), feedthrough=False),)

    def state_output(self, state):
        return {"s": state["s"]}

    def derivative(self, state, inputs):
        return {"s": (inputs["u"] - state["s"]) / self.tau}


class Spread(Block):
    """Broadcasting ``[B, 1]`` against ``[1, n]``: a per-system gain times a per-unit profile."""

    def __init__(self, n: int, gain: torch.Tensor) -> None:
        super().__init__()
        register_parameters(self, n, gain=gain, profile=torch.linspace(0.5, 1.5, n)[None])
        self.input_ports = (Port("u", (1,)),)
        self.output_ports = (Port("out", (n,)),)

    def output(self, state, inputs):
        return {"out": self.gain * self.profile * inputs["u"]}


class Readout(Block):
    """A small ``nn.Linear`` (parameters without gradients) and a ``tanh``."""

    def __init__(self, n: int) -> None:
        super().__init__()
        self.linear = nn.Linear(n, n, dtype=torch.float64)
        with torch.no_grad():
            self.linear.weight.copy_(torch.linspace(-0.5, 0.5, n * n).reshape(n, n))
            self.linear.bias.copy_(torch.linspace(0.0, 0.2, n))
        self.linear.requires_grad_(False)
        self.input_ports = (Port("u", (n,)),)
        self.output_ports = (Port("m", (n,)),)

    def output(self, state, inputs):
        return {"m": torch.tanh(self.linear(inputs["u"]))}


class Normaliser(Block):
    """``u / max(|u|, eps)`` with ``clamp_min``."""

    def __init__(self, n: int) -> None:
        super().__init__()
        self.input_ports = (Port("u", (n,)),)
        self.output_ports = (Port("out", (n,)),)

    def output(self, state, inputs):
        u = inputs["u"]
        return {"out": u / torch.linalg.vector_norm(u, dim=-1, keepdim=True).clamp_min(1e-6)}


class Squash(Block):
    """The body's command from three inputs: ``where``, ``clamp``, ``softplus``, ``sigmoid``."""

    def __init__(self, n: int) -> None:
        super().__init__()
        self.input_ports = (Port("a", (n,)), Port("b", (n,)), Port("c", (n,)))
        self.output_ports = (Port("command", (n,)),)

    def output(self, state, inputs):
        a, b, c = inputs["a"], inputs["b"], inputs["c"]
        raw = torch.where(c > 0, torch.nn.functional.softplus(a), torch.sigmoid(b))
        return {"command": torch.clamp(raw - 0.5, min=-1.0, max=1.0)}


def suite_circuit(body: Block, n: int) -> Circuit:
    """The twelve blocks around ``body`` (whose ``command`` and ``length`` have ``n`` values)."""
    systems = torch.arange(BATCH, dtype=torch.float64)
    blocks = {
        "body": body,
        "matsuoka": Matsuoka(n),
        "kuramoto": Kuramoto(n, omega=2.0 + 0.5 * systems),
        "mixer": Mixer(torch.eye(n, dtype=torch.float64) + 0.1 * systems[:, None, None] * torch.ones(n, n)),
        "permuter": Permuter(n),
        "polar": Polar(n),
        "stats": Stats(n),
        "leaky": Leaky(n, tau=0.3 + 0.1 * systems),
        "spread": Spread(n, gain=1.0 + 0.2 * systems),
        "readout": Readout(n),
        "normaliser": Normaliser(n),
        "squash": Squash(n),
        "counter": CrossingCounter(n),
    }
    wires = [
        "body.length -> matsuoka.feedback",
        "matsuoka.y -> mixer.u",
        "kuramoto.x -> permuter.u",
        "permuter.p -> polar.a",
        "permuter.g -> polar.b",
        "mixer.v -> stats.u",
        "polar.radius -> leaky.u",
        "stats.mean -> spread.u",
        "leaky.s -> readout.u",
        "spread.out -> normaliser.u",
        "readout.m -> squash.a",
        "normaliser.out -> squash.b",
        "polar.angle -> squash.c",
        "squash.command -> body.command",
        "kuramoto.x -> counter.u",
    ]
    return Circuit(blocks, wires)


RECORD = [
    "matsuoka.y",
    "kuramoto.theta",
    "mixer.v",
    "mixer.w",
    "polar.norm",
    "stats.running",
    "stats.peak",
    "leaky.s",
    "squash.command",
    "counter.count",
]


def test_suite_on_the_mass_spring_fused_equals_eager_float64_and_float32():
    circuit = suite_circuit(MassSpring(3), 3)
    for dtype, atol in ((torch.float64, 1e-12), (torch.float32, 1e-5)):
        runs = []
        for stepping in ("eager", "fused"):
            sim = Simulator(circuit, 0.01, record=[*RECORD, "body.pos"], every=5, chunk=20, stepping=stepping)
            with warnings.catch_warnings():
                warnings.filterwarnings("error", message=".*stepping")  # no fallback: all of it is fused
                runs.append(sim.run(circuit.initial_state(BATCH, dtype=dtype), 6.0, progress=False))
        eager, fused = runs
        assert fused.meta["stepping"] == "fused"
        assert fused.records["body", "pos"].dtype == dtype
        assert len(eager.events["counter.up"]) >= 2 * BATCH, "the counter's events are exercised"
        assert_runs_close(eager, fused, atol=atol)


def test_suite_on_a_mujoco_body_fused_equals_eager():
    runs = []
    for stepping in ("eager", "fused"):
        body = arm(batch=BATCH)
        circuit = suite_circuit(HeldBody.like(body), body.n_muscles)
        sim = Simulator(
            circuit,
            0.01,
            record=[*RECORD, "body.com_pos"],
            every=10,
            chunk=40,
            control_steps=2,
            body=body,
            stepping=stepping,
        )
        with warnings.catch_warnings():
            warnings.filterwarnings("error", message=".*(stepping|the body advances)")
            runs.append(sim.run(circuit.initial_state(BATCH), 3.0, progress=False))
        body.close()
    eager, fused = runs
    assert len(eager.events["counter.up"]) >= BATCH
    assert_runs_close(eager, fused, atol=1e-12)


def test_unsupported_operation_names_the_operation_and_the_block():
    class Sorter(Block):
        def __init__(self) -> None:
            super().__init__()
            self.state_ports = (Port("x", (3,)),)
            self.output_ports = (Port("x", (3,), feedthrough=False),)

        def state_output(self, state):
            return {"x": state["x"]}

        def derivative(self, state, inputs):
            return {"x": -torch.sort(state["x"], dim=-1).values}

    circuit = Circuit({"sorter": Sorter()})
    sim = Simulator(circuit, 0.01)
    yc, yd = circuit.pack(circuit.initial_state(2))
    with pytest.raises(FusionError, match=r"block 'sorter'.*sort"):
        FusedStepper(sim.step, lambda yc, yd: [], circuit, yc, yd, [], 1, 0.01)

    class Branching(Sorter):
        def derivative(self, state, inputs):
            return {"x": state["x"] if bool(state["x"].sum() > 0) else -state["x"]}

    circuit = Circuit({"branching": Branching()})
    sim = Simulator(circuit, 0.01)
    with pytest.raises(FusionError, match=r"could not be traced for fusion in block 'branching'"):
        FusedStepper(sim.step, lambda yc, yd: [], circuit, yc, yd, [], 1, 0.01)


def test_register_per_system_checks_its_batch_and_shape():
    with pytest.raises(ValueError, match=r"per-system value 'M' has shape \(3,\)"):
        Mixer(torch.ones(3))
    circuit = suite_circuit(MassSpring(3), 3)
    with pytest.raises(ValueError, match=r"parameter \w+\.\w+ has batch size 3, but the state has batch 2"):
        circuit.initial_state(2)
    # a shared constant of any shape is never taken for a batch: the Matsuoka matrix is [3, 3]
    assert "W" not in circuit.blocks["matsuoka"].parameter_batch_sizes()


def test_plain_tensor_attribute_is_read_as_a_constant():
    """A tensor held as a plain attribute (not registered) is fused as a constant of the trace."""
    block = Matsuoka(2)
    W = block.W
    del block.W
    block.W = W  # a plain attribute now
    circuit = Circuit(
        {"matsuoka": block, "body": MassSpring(2)}, ["matsuoka.y -> body.command", "body.length -> matsuoka.feedback"]
    )
    assert "blocks.matsuoka.W" not in dict(circuit.named_buffers())
    runs = [
        Simulator(circuit, 0.01, record=["matsuoka.y", "body.pos"], every=10, stepping=c).run(
            circuit.initial_state(2), 1.0, progress=False
        )
        for c in ("eager", "fused")
    ]
    assert runs[1].meta["stepping"] == "fused"
    assert_runs_close(*runs)
