"""The circuit and its body as a batched TorchRL environment (neurobody.envs.CircuitEnv): specs
from the ports pass TorchRL's own check, rollouts are [B, T], the action drives the chosen input
exactly as a constant there would, and partial resets reset only the systems they mark."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs.utils import check_env_specs

from neurobody import Simulator
from neurobody.architectures import PaperConfig
from neurobody.blocks.bifurcation import z_of_mu
from neurobody.blocks.held import HeldInput
from neurobody.circuit import WiringError
from neurobody.envs import CircuitEnv
from neurobody.experiments.massspring import massspring_circuit

PHASES = torch.tensor([[0.0, 2.0, -2.0], [0.0, -2.0, 2.0], [0.0, 1.0, 1.0]], dtype=torch.float64)
DT = 0.05
OBSERVED = ["phase.phi", "performance.E", "body.com_pos"]


def _env(batch: int = 3, **kwargs) -> CircuitEnv:
    circuit = massspring_circuit(PaperConfig(learning=0.0), initial_phase=PHASES[:batch])
    options = {"control_steps": 2, "action_bounds": (0.41, 0.73)} | kwargs
    return CircuitEnv(circuit, "cpg.z", OBSERVED, "performance.E", batch=batch, dt=DT, **options)


def test_specs_pass_torchrl_check_and_rollouts_are_batch_by_time():
    env = _env(max_steps=4)
    check_env_specs(env, seed=0)
    assert env.action_spec.shape == (3, 1) and env.observation_spec["phase", "phi"].shape == (3, 2)
    rollout = env.rollout(6, break_when_any_done=False)
    assert rollout.batch_size == (3, 6)
    assert rollout["next", "reward"].shape == (3, 6, 1) and rollout["next", "body", "com_pos"].shape == (3, 6, 2)
    assert rollout["next", "reward"].dtype == torch.float64
    # truncated after max_steps, then reset and counted again
    assert rollout["next", "truncated"][:, :, 0].tolist() == [[False, False, False, True, False, False]] * 3
    torch.testing.assert_close(rollout["next", "reward"], rollout["next", "performance", "E"])


def test_a_held_action_steps_the_circuit_as_a_constant_input_does():
    mu = 0.5
    z = float(z_of_mu(torch.tensor(mu, dtype=torch.float64), PaperConfig().eps_stable))
    env = _env(batch=2, control_steps=3)
    env.reset()
    action = TensorDict({"action": torch.full((2, 1), z, dtype=torch.float64)}, batch_size=[2])
    for _ in range(4):
        out = env.step(action.clone())["next"]
    # the same systems with z and mu held by the circuit's own constants (no controller)
    fixed = massspring_circuit(PaperConfig(learning=0.0, fixed_mu=mu), initial_phase=PHASES[:2])
    sim = Simulator(fixed, DT, progress=False)
    yc, yd = fixed.pack(fixed.initial_state(2))
    yc, yd, _, _ = sim.advance(yc, yd, torch.zeros((), dtype=torch.float64), 12)
    ref = fixed.read([fixed.resolve("body.com_pos")[0]], yc, yd)
    torch.testing.assert_close(out["body", "com_pos"], next(iter(ref.values())), rtol=0, atol=1e-12)


def test_the_action_can_replace_a_constant_input_and_partial_resets_keep_the_others():
    circuit = massspring_circuit(PaperConfig(learning=0.0, fixed_mu=0.0), initial_phase=PHASES[:2])
    env = CircuitEnv(circuit, "cpg.z", ["body.com_pos"], "phase.valid", batch=2, dt=DT)
    first = env.reset()
    last = env.rollout(5, break_when_any_done=False)[:, -1]["next"].clone()
    moved = last["body", "com_pos"].clone()
    assert bool((moved != first["body", "com_pos"]).all())
    # as a collector does: the current data with the systems to reset marked
    last["_reset"] = torch.tensor([[True], [False]])
    again = env.reset(last)
    torch.testing.assert_close(again["body", "com_pos"][0], first["body", "com_pos"][0])
    torch.testing.assert_close(again["body", "com_pos"][1], moved[1])


def test_bad_ports_are_named():
    circuit = massspring_circuit(PaperConfig(learning=0.0), initial_phase=PHASES[:1])
    with pytest.raises(WiringError, match="cpg.x is not an input port"):
        CircuitEnv(circuit, "cpg.x", ["phase.phi"], "performance.E", batch=1, dt=DT)
    with pytest.raises(ValueError, match="reward phase.phi has shape"):
        CircuitEnv(circuit, "cpg.z", ["phase.phi"], "phase.phi", batch=1, dt=DT)
    with pytest.raises(KeyError, match="no state or output 'nope'"):
        CircuitEnv(circuit, "cpg.z", ["phase.nope"], "performance.E", batch=1, dt=DT)
    with pytest.raises(WiringError, match="block name.*cpg.*already"):
        circuit.rewired({"cpg": HeldInput((1,))}, ["cpg.value -> cpg.z"])
    with pytest.raises(ValueError, match="action_bounds"):
        CircuitEnv(circuit, "cpg.z", ["phase.phi"], "performance.E", batch=1, dt=DT, action_bounds=(1.0, 0.0))


def test_the_muscle_commands_can_be_the_action():
    circuit = massspring_circuit(PaperConfig(learning=0.0), initial_phase=PHASES[:2])
    env = CircuitEnv(circuit, "body.command", ["body.length"], "performance.E", batch=2, dt=DT, action_bounds=(-2, 2))
    check_env_specs(env, seed=1)
    assert env.action_spec.shape == (2, 3)
    # the alpha motor neurons no longer drive the body: a zero command leaves it at rest
    rollout = env.rollout(3, lambda td: td.set("action", torch.zeros(2, 3, dtype=torch.float64)))
    torch.testing.assert_close(rollout["next", "body", "length"], torch.full((2, 3, 3), 2.0, dtype=torch.float64))


def test_the_fused_environment_equals_the_eager_one():
    """The control steps run through the fused step (observations and reward read in the same
    call), and give the eager environment's rollout."""
    envs = [_env(batch=3, control_steps=4, fused=fused) for fused in (True, False)]
    torch.manual_seed(0)
    actions = 0.41 + 0.32 * torch.rand(5, 3, 1, dtype=torch.float64)
    rollouts = []
    for env in envs:
        env.reset()
        steps = [env.step(TensorDict({"action": a}, batch_size=[3]))["next"] for a in actions]
        rollouts.append(torch.stack(steps, dim=1))
    assert [env.stepping for env in envs] == ["fused", "eager"]
    for key in [("phase", "phi"), ("performance", "E"), ("body", "com_pos"), "reward"]:
        torch.testing.assert_close(rollouts[0][key], rollouts[1][key], rtol=0, atol=1e-12, msg=str(key))
