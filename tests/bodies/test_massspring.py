"""The native mass-spring body, eqs (13)-(16)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from bodies import MassSpring
from neurobody import Block, Circuit, Port, rk4_step
from neurobody.block import register_parameters
from neurobody.body import check_body_ports


def reference_derivative(pos, vel, command, n, mass, k0, c, r, dist, angle0, fe):
    """Eqs (13)-(16) for one system, muscle by muscle, in numpy."""
    acc = np.zeros(2)
    for i in range(n):
        a = angle0 + 2 * math.pi * i / n
        p = dist[i] * np.array([math.cos(a), math.sin(a)])
        d = pos - p
        length = math.sqrt(d @ d)
        e = d / length
        ldot = e @ vel
        k = k0[i] + math.tanh(command[i])
        acc += (-k * (length - r[i]) - c[i] * ldot) * e
    return vel, acc / mass + fe


def as_units(v, b, n):
    v = np.asarray(v, dtype=float)
    return np.broadcast_to(v.reshape(b, -1) if v.ndim else v, (b, n))


@pytest.mark.parametrize("n", [3, 4, 5])
def test_derivative_matches_equations(n):
    g = torch.Generator().manual_seed(n)
    b = 6
    mass = 0.5 + torch.rand(b, generator=g, dtype=torch.float64)  # per batch element
    k0 = 0.5 + torch.rand(b, n, generator=g, dtype=torch.float64)  # per unit and batch element
    damping = 1.5
    rest = 1.0 + 0.2 * torch.rand(b, n, generator=g, dtype=torch.float64)
    dist = 1.5 + torch.rand(b, generator=g, dtype=torch.float64)
    fe = torch.randn(b, 2, generator=g, dtype=torch.float64)
    body = MassSpring(n, mass=mass, k0=k0, damping=damping, rest_length=rest, anchor_distance=dist, external_force=fe)
    state = {
        "pos": 0.5 * torch.randn(b, 2, generator=g, dtype=torch.float64),
        "vel": torch.randn(b, 2, generator=g, dtype=torch.float64),
    }
    command = 2 * torch.randn(b, n, generator=g, dtype=torch.float64)
    d = body.derivative(state, {"command": command})
    out = body.state_output(state) | body.output(state, {"command": command})
    for j in range(b):
        dp, dv = reference_derivative(
            state["pos"][j].numpy(),
            state["vel"][j].numpy(),
            command[j].numpy(),
            n,
            float(mass[j]),
            k0[j].numpy(),
            np.full(n, damping),
            rest[j].numpy(),
            np.full(n, float(dist[j])),
            math.pi / 2,
            fe[j].numpy(),
        )
        np.testing.assert_allclose(d["pos"][j].numpy(), dp, rtol=1e-13, atol=1e-14)
        np.testing.assert_allclose(d["vel"][j].numpy(), dv, rtol=1e-12, atol=1e-13)
    # ib = (k/k0)((l - r)/r), section 3.2
    k = k0 + torch.tanh(command)
    torch.testing.assert_close(out["ib"], (k / k0) * (out["length"] - rest) / rest, rtol=1e-14, atol=1e-14)
    torch.testing.assert_close(out["com_pos"], state["pos"])
    torch.testing.assert_close(out["com_vel"], state["vel"])
    assert d["pos"].shape == (b, 2) and d["vel"].shape == (b, 2)
    check_body_ports(body, n)


def test_ports_and_geometry():
    body = MassSpring(4, anchor_distance=2.5, anchor_angle=0.0)
    assert body.n_muscles == 4 and body.com_dim == 2
    assert float(body.equilibrium_length) == 2.5
    anchors = body.anchors()[0]
    torch.testing.assert_close(anchors, torch.tensor([[2.5, 0.0], [0.0, 2.5], [-2.5, 0.0], [0.0, -2.5]]).double())
    out = body.state_output({"pos": torch.zeros(1, 2).double(), "vel": torch.zeros(1, 2).double()})
    torch.testing.assert_close(out["length"], torch.full((1, 4), 2.5).double())
    assert {p.name: p.feedthrough for p in body.output_ports} == {
        "length": False,
        "velocity": False,
        "com_pos": False,
        "com_vel": False,
        "ib": True,
    }


def simulate(circuit, yc, yd, dt, n_steps, record):
    values = [record(yc)]
    t = 0.0
    for _ in range(n_steps):
        yc = rk4_step(lambda t, y: circuit.derivative(y, yd), t, yc, dt)
        t += dt
        values.append(record(yc))
    return yc, values


def test_equal_commands_centre_is_equilibrium_and_attracts():
    circuit = Circuit(blocks={"body": MassSpring()}, constants={"body.command": 0.3})
    yc, yd = circuit.pack(circuit.initial_state(3))
    torch.testing.assert_close(circuit.derivative(yc, yd), torch.zeros_like(yc), rtol=0, atol=1e-14)
    yc = yc.clone()
    yc[0:2] = torch.tensor([[0.3, -0.2], [-0.4, 0.1], [0.0, 0.5]], dtype=torch.float64).T  # flat states are [D, B]
    yc, _ = simulate(circuit, yc, yd, 0.05, 600, lambda y: None)  # 30 s, many damping times
    assert float(yc.abs().max()) < 1e-6


def mechanical_energy(body, yc, k):
    state = {"pos": yc[0:2].T, "vel": yc[2:4].T}
    length = body.state_output(state)["length"]
    return 0.5 * body.mass * (yc[2:4].T ** 2).sum(-1) + (0.5 * k * (length - body.rest_length) ** 2).sum(-1)


def test_damping_dissipates_energy():
    body = MassSpring(3, damping=torch.tensor([0.5, 2.0], dtype=torch.float64))  # per batch element
    command = torch.tensor([0.3, -0.5, 1.0], dtype=torch.float64)
    circuit = Circuit(blocks={"body": body}, constants={"body.command": command})
    yc, yd = circuit.pack(circuit.initial_state(2))
    yc = yc.clone()
    yc[0:4] = torch.tensor([[0.5, -0.3, 0.4, 0.8], [-0.2, 0.6, -1.0, 0.1]], dtype=torch.float64).T
    k = 1.0 + torch.tanh(command)
    _, energy = simulate(circuit, yc, yd, 0.02, 1500, lambda y: mechanical_energy(body, y, k))
    energy = torch.stack(energy)
    assert bool((energy[1:] <= energy[:-1] + 1e-13).all())
    assert bool((energy[0] - energy[-1] > 0.3).all())  # it settles at the (off-centre) equilibrium's energy
    assert bool((energy[-100] - energy[-1] < 1e-3 * (energy[0] - energy[-1])).all())


class SineDriver(Block):
    """A test driver: a clock state ``t`` and the command ``amplitude * sin(omega t + 2 pi i / N)``."""

    def __init__(self, n: int) -> None:
        super().__init__()
        register_parameters(self, n, phase=(2 * math.pi / n) * torch.arange(n, dtype=torch.float64)[None])
        self.state_ports = (Port("t", (1,)),)
        self.output_ports = (Port("command", (n,), feedthrough=False),)

    def derivative(self, state, inputs):
        return {"t": torch.ones_like(state["t"])}

    def state_output(self, state):
        return {"command": 3.0 * torch.sin(1.7 * state["t"] + self.phase)}


def test_literal_geometry_never_moves():
    """anchor_distance == rest_length: no force at the centre whatever the stiffness."""
    body = MassSpring(3, anchor_distance=1.0, rest_length=1.0)
    g = torch.Generator().manual_seed(0)
    at_rest = {"pos": torch.zeros(8, 2, dtype=torch.float64), "vel": torch.zeros(8, 2, dtype=torch.float64)}
    for _ in range(5):
        command = 5 * torch.randn(8, 3, generator=g, dtype=torch.float64)
        d = body.derivative(at_rest, {"command": command})
        assert float(d["vel"].abs().max()) < 1e-15 and float(d["pos"].abs().max()) == 0.0
    circuit = Circuit(blocks={"drive": SineDriver(3), "body": body}, wires=["drive.command -> body.command"])
    yc, yd = circuit.pack(circuit.initial_state(2))
    yc, _ = simulate(circuit, yc, yd, 0.05, 400, lambda y: None)
    assert float(yc[1:].abs().max()) < 1e-13  # the body's pos and vel; yc[0] is the clock
    # the pre-stretched default does move under the same drive
    circuit = Circuit(blocks={"drive": SineDriver(3), "body": MassSpring(3)}, wires=["drive.command -> body.command"])
    yc, yd = circuit.pack(circuit.initial_state(1))
    yc, _ = simulate(circuit, yc, yd, 0.05, 100, lambda y: None)
    assert float(yc[1:3].norm()) > 1e-2


def test_validation():
    with pytest.raises(ValueError, match="muscles"):
        MassSpring(1)
    for kwargs, name in [
        ({"mass": 0.0}, "mass"),
        ({"rest_length": -1.0}, "rest_length"),
        ({"anchor_distance": torch.tensor([1.0, 0.0])}, "anchor_distance"),
        ({"damping": -0.1}, "damping"),
        ({"external_force": (1.0, 2.0, 3.0)}, "external_force"),
    ]:
        with pytest.raises(ValueError, match=name):
            MassSpring(3, **kwargs)
    MassSpring(3, damping=0.0)


@pytest.mark.parametrize("n", [4, 5])
def test_more_muscles_run(n):
    circuit = Circuit(blocks={"body": MassSpring(n)}, constants={"body.command": torch.linspace(-1, 1, n)})
    yc, yd = circuit.pack(circuit.initial_state(2))
    yc, _ = simulate(circuit, yc, yd, 0.05, 50, lambda y: None)
    assert bool(torch.isfinite(yc).all()) and float(yc[0:2].norm()) > 1e-3


def test_per_batch_parameter_batch_check():
    circuit = Circuit(blocks={"body": MassSpring(3, mass=torch.tensor([1.0, 2.0]))}, constants={"body.command": 0.0})
    with pytest.raises(ValueError, match="batch"):
        circuit.initial_state(3)


def test_compiles():
    body = MassSpring(3)
    state = {"pos": torch.randn(4, 2, dtype=torch.float64), "vel": torch.randn(4, 2, dtype=torch.float64)}
    command = torch.randn(4, 3, dtype=torch.float64)
    eager = body.derivative(state, {"command": command})["vel"]
    compiled = torch.compile(lambda s, u: body.derivative(s, {"command": u})["vel"], fullgraph=True)
    torch.testing.assert_close(compiled(state, command), eager)
