"""Gradients through eager stepping: a block's ``nn.Parameter`` and a per-system parameter that
requires a gradient get the derivative of a loss on the recorded trajectory through RK4, discrete
updates with events and the mass-spring body, equal to central finite differences; a compiled
path steps such a circuit eagerly with a warning, and a MuJoCo body says it is not
differentiable."""

from __future__ import annotations

import pytest
import torch

from neurobody import Circuit, Simulator
from neurobody.architectures import PaperConfig, paper_circuit
from neurobody.body import HeldBody
from neurobody.experiments.massspring import massspring_circuit
from tests.helpers import CrossingCounter, Spring, arm


def _spring_loss(circuit: Circuit, stepping="eager") -> tuple[torch.Tensor, object]:
    sim = Simulator(circuit, 0.01, record=["spring.q", "count.count"], every=5, stepping=stepping)
    run = sim.run(circuit.initial_state(1), 3.0, progress=False)
    return (run.records["spring", "q"] ** 2).mean(), run


def _central_difference(loss, parameter: torch.Tensor, h: float = 1e-6) -> torch.Tensor:
    """d loss / d parameter, element by element, by central differences."""
    grad = torch.zeros_like(parameter)
    with torch.no_grad():
        for i in range(parameter.numel()):
            flat = parameter.view(-1)
            flat[i] += h
            up = float(loss())
            flat[i] -= 2 * h
            down = float(loss())
            flat[i] += h
            grad.view(-1)[i] = (up - down) / (2 * h)
    return grad


def _spring_circuit() -> Circuit:
    return Circuit({"spring": Spring(2.5, damping=0.1), "count": CrossingCounter()}, ["spring.q -> count.u"])


def test_an_nn_parameter_gets_its_gradient_through_rk4_and_events():
    circuit = _spring_circuit()
    loss, run = _spring_loss(circuit)
    assert len(run.events["count.up"]) >= 1  # a discrete update with events on the way
    loss.backward()
    omega = circuit.blocks["spring"].omega
    want = _central_difference(lambda: _spring_loss(circuit)[0], omega.data)
    torch.testing.assert_close(omega.grad, want, rtol=1e-6, atol=0)
    assert abs(float(omega.grad)) > 1e-3


def test_per_system_parameters_get_their_gradients_through_the_mass_spring():
    """The paper's circuit on the mass-spring, the CPGs' tau one per system: each system's
    gradient is its own loss's derivative (the systems do not mix)."""
    tau = torch.tensor([1.0, 1.2], dtype=torch.float64, requires_grad=True)

    def loss(tau: torch.Tensor) -> torch.Tensor:
        circuit = massspring_circuit(PaperConfig(tau=tau), initial_phase=torch.tensor([[0.0, 2.0, -2.0]] * 2))
        sim = Simulator(circuit, 0.02, record=["body.pos", "cpg.x"], every=5)
        run = sim.run(circuit.initial_state(2), 2.0, progress=False)
        return (run.records["cpg", "x"] ** 2).mean(dim=(1, 2)) + run.records["body", "pos"][:, -1, 0]

    loss(tau).sum().backward()
    # tau[b] moves system b's loss only: the sum's differences are each system's
    perturbed = tau.detach().clone()
    want = _central_difference(lambda: loss(perturbed).sum(), perturbed)
    torch.testing.assert_close(tau.grad, want, rtol=1e-6, atol=1e-9)


def test_the_fused_path_steps_a_circuit_needing_gradients_eagerly():
    circuit = _spring_circuit()
    with pytest.warns(UserWarning, match=r"blocks\.spring\.omega require\(s\) a gradient.*stepping loop instead"):
        fused, run = _spring_loss(circuit, stepping="fused")
    assert run.meta["stepping"] == "loop"
    fused.backward()
    got = circuit.blocks["spring"].omega.grad.clone()
    circuit.blocks["spring"].omega.grad = None
    _spring_loss(circuit)[0].backward()
    assert torch.equal(got, circuit.blocks["spring"].omega.grad)


def test_a_mujoco_body_is_not_differentiable_and_says_so():
    body = arm(batch=1)
    tau = torch.tensor([1.0], dtype=torch.float64, requires_grad=True)
    circuit = paper_circuit(HeldBody.like(body), PaperConfig(performance="speed", tau=tau))
    sim = Simulator(circuit, 0.01, every=2, control_steps=2, body=body)
    with pytest.raises(ValueError, match=r"require\(s\) a gradient, but the body MujocoBody .* not differentiable"):
        sim.run(circuit.initial_state(1), 0.1, progress=False)
    body.close()
