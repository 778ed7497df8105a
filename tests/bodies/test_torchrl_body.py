"""A TorchRL environment as an external body (bodies.torchrl_body): dm_control's cheetah under the
paper's circuit, a batch equal to single runs, the declared muscle map, bad input named."""

from __future__ import annotations

import math

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import DMControlEnv, SerialEnv

from bodies.torchrl_body import JointSignals, MuscleMap, TorchRLBody, dm_control_map
from neurobody import Simulator
from neurobody.architectures import paper_circuit
from neurobody.body import HeldBody
from neurobody.experiments.robot_engine import robot_config
from tests.helpers import RECIPES

KEYS = ["performance.E", "controller.mu", "cpg.x", "body.length", "body.ib", "body.com_vel", "body.com_pos"]


def _cheetah() -> DMControlEnv:
    return DMControlEnv("cheetah", "run", time_limit=math.inf)


def _closed_loop(env, batch: int, learning, phases) -> Simulator:
    body = TorchRLBody(env, dm_control_map(_cheetah()), control_dt=0.01)
    config = robot_config(0.2, speed_scale=0.1, learning=learning)
    circuit = paper_circuit(HeldBody.like(body), config, initial_phase=phases)
    return Simulator(circuit, 0.01, record=KEYS, every=2, control_steps=1, body=body, progress=False)


def test_the_cheetah_steps_under_the_circuit_and_a_batch_equals_single_runs():
    phases = (2 * torch.rand(2, 12, generator=torch.Generator().manual_seed(1), dtype=torch.float64) - 1) * math.pi
    learning = torch.tensor([0.0, 1.0], dtype=torch.float64)
    serial = SerialEnv(2, _cheetah)
    serial.set_seed(7)
    sim = _closed_loop(serial, 2, learning, phases)
    batched = sim.run(sim.circuit.initial_state(2), 0.3)
    assert batched.records["body", "length"].shape == (2, 16, 12)
    seed = 7
    for b in range(2):
        env = _cheetah()
        seed = env.set_seed(seed)  # a SerialEnv seeds its k-th body with the k-th seed of this chain
        one = _closed_loop(env, 1, float(learning[b]), phases[b : b + 1])
        single = one.run(one.circuit.initial_state(1), 0.3)
        for key in KEYS:
            block, port = key.split(".")
            torch.testing.assert_close(
                batched.records[block, port][b : b + 1], single.records[block, port], rtol=0, atol=1e-10
            )
    assert float(batched.records["body", "com_vel"].abs().max()) > 1e-3  # the body moved


def test_the_muscle_map_gives_antagonists_and_a_torque_from_their_stiffness_difference():
    joints = (JointSignals(("q", 0), ("qd", 0)),)
    m = MuscleMap(joints, ("qd", (0,)), moment_arm=0.5, damping=0.0)
    obs = TensorDict({"q": torch.tensor([[0.2]]), "qd": torch.tensor([[1.0]])}, batch_size=[1])
    length, velocity = m.muscles(obs)
    torch.testing.assert_close(length, torch.tensor([[1.9, 2.1]], dtype=torch.float64))
    torch.testing.assert_close(velocity, torch.tensor([[-0.5, 0.5]], dtype=torch.float64))
    # equal stiffness: the pair pulls the joint back to q = 0 (a^2 (k_f + k_e) q = 0.5 * 2 * 0.1)
    torch.testing.assert_close(m.action(obs, torch.zeros(1, 2)), torch.tensor([[-0.1]], dtype=torch.float64))
    stiff_flexor = torch.tensor([[10.0, 0.0]])
    assert float(m.action(obs, stiff_flexor)) > 0
    with pytest.raises(ValueError, match="moment_arm must be > 0"):
        MuscleMap(joints, ("qd", (0,)), moment_arm=0.0)


def test_the_cheetah_renders_as_a_mujoco_body_does():
    env = _cheetah()
    body = TorchRLBody(env, dm_control_map(env))
    body.advance(torch.zeros(1, body.n_muscles), body.control_dt)
    try:
        frame = body.render(width=96, height=64, camera=0, effects=False, trails=[[[0, 0, 0.5], [1, 0, 0.5]]])
    except RuntimeError as err:  # no GL backend on this machine
        pytest.skip(str(err))
    finally:
        body.close()
    assert frame.shape == (64, 96, 3) and frame.dtype.name == "uint8" and frame.std() > 0


def test_a_mismatched_map_or_step_is_named():
    env = _cheetah()
    joints = (JointSignals(("position", 2), ("velocity", 3)),)
    with pytest.raises(ValueError, match="action has shape \\(6,\\), the muscle map 1 joints"):
        TorchRLBody(env, MuscleMap(joints, ("velocity", (0,))))
    body = TorchRLBody(env, dm_control_map(env))
    with pytest.raises(ValueError, match="not a multiple of the environment's 0.01 s"):
        body.advance(torch.zeros(1, 12), 0.015)
    with pytest.raises(ValueError, match="SerialEnv is not a DMControlEnv"):
        TorchRLBody(SerialEnv(1, _cheetah), dm_control_map(env))


@pytest.mark.slow
def test_cheetah_recipe_writes_its_figures_video_and_summary(tmp_path, monkeypatch):

    from neurobody.experiments.cheetah import CheetahExploration

    monkeypatch.syspath_prepend(str(RECIPES))
    recipe = __import__("cheetah_explore")
    out = tmp_path / "cheetah"
    summary = recipe.main(["--out", str(out), "--seeds", "2", "--duration", "1", "--video-seconds", "0.5"])
    for name in ("time_courses.png", "distance.png", "summary.json"):
        assert (out / name).stat().st_size > 0, name
    assert CheetahExploration.load(out / "summary.json").to_json() == summary
    assert summary["simulated_time_s"] == pytest.approx(1.0)
    assert summary["replay_max_abs_E_difference"] == 0.0  # the replay retraces the batch
    if summary["render_error"] is None:
        assert (out / "best_behaviour.mp4").stat().st_size > 0
