"""The MuJoCo bodies of sections 4.5-4.6: muscle law, swimming, walking, batching, errors, rendering."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch

from bodies.mujoco import (
    BodyUnstableError,
    MJCFError,
    MujocoBody,
    MuscleMapError,
    MuscleSpec,
    write_video,
)
from bodies.quadruped import LEGS, quadruped_body
from bodies.suite import suite_body
from bodies.swimmer import swimmer_body
from neurobody.body import BODY_OUTPUTS

CONTROL_DT = 0.02

HINGE = """<mujoco>
  <compiler angle="radian"/>
  <option gravity="0 0 0"/>
  <worldbody>
    <body name="base">
      <joint name="slide" type="slide" axis="1 0 0"/>
      <geom type="sphere" size="0.05"/>
      <body name="arm">
        <joint name="hinge" type="hinge" axis="0 0 1" range="-0.2 0.8"/>
        <geom type="capsule" size="0.01" fromto="0 0 0 0.2 0 0"/>
      </body>
      <body name="knob">
        <joint name="ball" type="ball"/>
        <geom type="sphere" size="0.01" pos="0 0 0.1"/>
      </body>
    </body>
  </worldbody>
</mujoco>"""


def pair_drive(u: np.ndarray) -> np.ndarray:
    """Commands ``[..., 2n]`` that turn joint ``i`` towards ``+r`` for ``u_i > 0``: flexor ``u``, extensor ``-u``."""
    return np.stack([u, -u], axis=-1).reshape(*u.shape[:-1], -1)


def drive(body: MujocoBody, commands, duration: float) -> list[dict[str, torch.Tensor]]:
    """Run ``commands(t) -> [B, N]`` over control steps of 20 ms; return the observations after each."""
    out = []
    for k in range(round(duration / CONTROL_DT)):
        body.advance(torch.from_numpy(np.asarray(commands(k * CONTROL_DT), dtype=np.float64)), CONTROL_DT)
        out.append(body.observe())
    return out


def swim_commands(phases: np.ndarray, period: float = 1.0, amp: float = 2.0):
    """Sinusoidal arm drive of the given per-arm phases ``[B, n_arms]``."""
    return lambda t: pair_drive(amp * np.sin(2 * math.pi * t / period + phases))


def trot_commands(t: float, reverse: bool = False, period: float = 1.0, swing: float = 1.0, lift: float = 2.0):
    """A hand-made trot: diagonal legs in phase, each foot lifted a quarter period ahead of its forward swing."""
    w, h, v = 2 * math.pi / period, [], []
    for leg, azimuth in LEGS.items():
        phase = 0.0 if leg in ("front_left", "back_right") else math.pi
        forward = -math.copysign(1.0, math.sin(azimuth))  # the hip_h angle sign that swings the foot forward
        h.append(forward * swing * math.sin(w * t + phase))
        v.append(lift * math.sin(w * t + phase + (-1 if reverse else 1) * math.pi / 2))
    return pair_drive(np.array(h + v))


# ---------------------------------------------------------------------------- the muscle law
def test_pair_torque_is_the_paper_muscle_law():
    """Eqs 15-16 per muscle, with antagonistic lengths, summed over the pair on one hinge."""
    s, c, k0 = 0.7, 0.05, 1.0
    body = MujocoBody(HINGE, [MuscleSpec("hinge")], stiffness_scale=s, damping=c, k0=k0)
    (pair,) = body.muscle_map
    r, neutral = pair.rest_angle, pair.neutral
    assert (r, neutral) == pytest.approx((0.5, 0.3))  # half the range, its middle
    model, data = body.model, mujoco.MjData(body.model)
    hinge = model.joint("hinge")
    rng = np.random.default_rng(1)
    for _ in range(20):
        theta, theta_dot = rng.uniform(-0.5, 1.1), rng.normal(0, 2)
        u = np.tanh(rng.normal(0, 2, 2))
        data.qpos[hinge.qposadr[0]], data.qvel[hinge.dofadr[0]] = theta, theta_dot
        data.ctrl[:] = u
        mujoco.mj_forward(model, data)
        torque = 0.0
        for gear, ui, force in zip((-1.0, 1.0), u, data.actuator_force, strict=True):
            length, velocity = 2 * r + gear * (theta - neutral), gear * theta_dot
            law = -s * (k0 + ui) * (length - r) - c * velocity
            assert force == pytest.approx(law, rel=1e-12, abs=1e-12)
            torque += gear * law
        assert data.qfrc_actuator[hinge.dofadr[0]] == pytest.approx(torque, rel=1e-12, abs=1e-12)


def test_antagonistic_lengths_and_observed_force():
    body = MujocoBody(HINGE, ["hinge"], stiffness_scale=0.3, damping=0.01, ib="force")
    obs = body.observe()
    assert set(obs) == set(BODY_OUTPUTS)
    assert all(v.dtype == torch.float64 for v in obs.values())
    assert obs["length"].shape == (1, 2) and obs["com_pos"].shape == (1, 3)
    # qpos0 = 0 lies 0.3 rad below neutral: the flexor is longer than 2r, the extensor shorter
    assert obs["length"][0].tolist() == pytest.approx([1.0 + 0.3, 1.0 - 0.3])
    body.advance(torch.tensor([[3.0, -3.0]]), 0.5)  # a stiff flexor turns the joint towards neutral + r
    obs = body.observe()
    theta = body.joint_positions(["hinge"])[0, 0]
    assert theta > 0.3
    assert obs["length"][0, 0] < obs["length"][0, 1]
    assert obs["length"][0].sum() == pytest.approx(4 * 0.5)
    assert obs["velocity"][0, 0] == pytest.approx(-obs["velocity"][0, 1])
    np.testing.assert_allclose(obs["ib"].numpy()[0], body._sim.data(0).actuator_force, rtol=1e-12)


# ---------------------------------------------------------------------------- the swimmer (section 4.5.1)
def test_swimmer_without_fluid_does_not_translate():
    """The integrator-artefact guard: internal muscle forces alone must not move the centre of mass."""
    body = swimmer_body(batch=2, fluid_density=0.0, fluid_viscosity=0.0)
    start = body.observe()["com_pos"].clone()
    phases = np.array([[0.0, math.pi, math.pi], [0.0, 0.0, 0.0]])
    observations = drive(body, swim_commands(phases), 3.0)
    drift = max(float((o["com_pos"] - start)[:, :2].norm(dim=1).max()) for o in observations)
    assert drift < 1e-3
    assert abs(body.joint_positions(["arm_1"])).max() > 0.2  # the arms did swing


def test_coordinated_arms_swim_farther_than_synchronous_flapping():
    phases = np.array([[0.0, math.pi, math.pi], [0.0, 0.0, 0.0]])
    body = swimmer_body(batch=2)
    start = body.observe()["com_pos"].clone()
    end = drive(body, swim_commands(phases), 10.0)[-1]["com_pos"]
    coordinated, synchronous = (end - start)[:, :2].norm(dim=1).tolist()
    assert coordinated > 0.3  # about 0.56 m in 10 s
    assert synchronous < 0.02
    assert coordinated > 10 * synchronous


@pytest.mark.parametrize("sign", [-1.0, 1.0])
def test_swimmer_ib_is_the_fin_angle_with_opposite_signs(sign):
    body = swimmer_body(batch=1, fin_ib_sign=sign)
    drive(body, swim_commands(np.array([[0.0, 1.0, 2.0]])), 0.5)
    ib = body.observe()["ib"][0].numpy()
    fins = body.joint_positions([f"fin_{i}" for i in range(3)])[0]
    # the flexor (muscle 2i) gets -sign * angle, the extensor +sign * angle
    np.testing.assert_array_equal(ib, np.stack([-sign * fins, sign * fins], axis=-1).reshape(-1))
    assert np.abs(fins).min() > 0
    assert swimmer_body().muscle_map.pairs[0].ib_joint_sign == -1.0  # the default: the flexor gets +angle


# ---------------------------------------------------------------------------- the quadruped (section 4.6)
def test_quadruped_stands():
    body = quadruped_body(batch=1)
    heights = [float(o["com_pos"][0, 2]) for o in drive(body, lambda t: np.zeros((1, 16)), 2.0)]
    assert min(heights) > 0.18  # it starts at 0.22 m; lying on its belly is 0.13 m


def test_hand_made_trot_moves_forward_and_reversed_lift_backward():
    body = quadruped_body(batch=2)
    start = body.observe()["com_pos"].clone()
    end = drive(body, lambda t: np.stack([trot_commands(t), trot_commands(t, reverse=True)]), 5.0)[-1]["com_pos"]
    forward, backward = (end - start)[:, 0].tolist()
    assert forward > 0.5  # about 1 m in 5 s
    assert backward < -0.5


# ---------------------------------------------------------------------------- batching
@pytest.mark.parametrize("make", [swimmer_body, quadruped_body], ids=["swimmer", "quadruped"])
def test_batch_equals_single_runs(make):
    rng = np.random.default_rng(0)
    probe = make(batch=1)
    amps = rng.uniform(0.5, 2.0, (3, probe.n_muscles))
    phases = rng.uniform(0, 2 * math.pi, (3, probe.n_muscles))

    def commands(t):
        return amps * np.sin(2 * math.pi * t + phases)

    ends = {}
    for backend in ("native", "batch"):
        batched = ends[backend] = drive(make(batch=3, body_kwargs={"backend": backend}), commands, 1.0)[-1]
        for i in range(3):
            one = make(batch=1, body_kwargs={"backend": backend})
            single = drive(one, lambda t, i=i: commands(t)[i : i + 1], 1.0)[-1]
            for key in BODY_OUTPUTS:
                torch.testing.assert_close(batched[key][i : i + 1], single[key], rtol=0, atol=0)
    looped = drive(make(batch=3, body_kwargs={"backend": "loop"}), commands, 1.0)[-1]
    for key in BODY_OUTPUTS:
        torch.testing.assert_close(ends["batch"][key], looped[key], rtol=0, atol=0)
        # the native backend's tanh is C's, the others' NumPy's: the same to rounding
        torch.testing.assert_close(ends["native"][key], looped[key], rtol=0, atol=1e-12)


def test_reset_restores_the_initial_state():
    body = swimmer_body(batch=2)
    first = body.observe()
    drive(body, swim_commands(np.zeros((2, 3))), 0.2)
    assert body.time == pytest.approx(0.2)
    body.reset()
    assert body.time == 0
    for key, value in body.observe().items():
        torch.testing.assert_close(value, first[key], rtol=0, atol=0)


@pytest.mark.parametrize("backend", ["batch", "loop"])
def test_state_round_trip_continues_exactly(backend):
    """get_state/set_state carry everything a simulation's future depends on (replays of long runs)."""
    body = quadruped_body(batch=2, body_kwargs={"backend": backend})
    drive(body, lambda t: np.stack([trot_commands(t), trot_commands(t, reverse=True)]), 0.3)
    state, before, t0 = body.get_state(), body.observe(), body.time
    later = drive(body, lambda t: np.stack([trot_commands(t)] * 2), 0.3)[-1]
    body.set_state(state)
    assert body.time == pytest.approx(t0)
    for key, value in body.observe().items():
        torch.testing.assert_close(value, before[key], rtol=0, atol=0)
    again = drive(body, lambda t: np.stack([trot_commands(t)] * 2), 0.3)[-1]
    for key in BODY_OUTPUTS:
        torch.testing.assert_close(again[key], later[key], rtol=0, atol=0)
    with pytest.raises(ValueError, match="expected"):
        body.set_state(state[:1])


def test_site_positions_are_the_world_positions():
    body = quadruped_body(batch=2)
    drive(body, lambda t: np.stack([trot_commands(t)] * 2), 0.2)
    feet = body.site_positions([f"foot_{leg}" for leg in LEGS])
    assert feet.shape == (2, 4, 3)
    data = body._sim.data(1)
    np.testing.assert_allclose(feet[1, 2], data.site("foot_back_left").xpos, rtol=0, atol=1e-12)
    assert ((abs(feet[:, :, 2]) < 0.005).sum(axis=1) >= 2).all()  # mid-trot, two soles on the floor


# ---------------------------------------------------------------------------- errors
def test_unknown_joint_lists_the_model_joints():
    with pytest.raises(MuscleMapError, match=r"'elbow' is not a joint.*hinge \(hinge\).*ball \(ball\)"):
        MujocoBody(HINGE, ["elbow"])


def test_muscle_on_a_ball_or_free_joint_is_refused():
    with pytest.raises(MuscleMapError, match="'ball' is a ball joint"):
        MujocoBody(HINGE, ["ball"])
    free = "<mujoco><worldbody><body><freejoint name='root'/><geom size='0.1'/></body></worldbody></mujoco>"
    with pytest.raises(MuscleMapError, match="'root' is a free joint"):
        MujocoBody(free, ["root"])


def test_bad_ib_joint_and_empty_map():
    with pytest.raises(MuscleMapError, match="ib_joint 'fin'"):
        MujocoBody(HINGE, [MuscleSpec("hinge", ib_joint="fin")])
    with pytest.raises(MuscleMapError, match="names no joint"):
        MujocoBody(HINGE, [])


def test_model_sources(tmp_path):
    path = tmp_path / "hinge.xml"
    path.write_text(HINGE)
    from_file = MujocoBody(path, ["hinge"])
    from_spec = MujocoBody(mujoco.MjSpec.from_string(HINGE), ["hinge"])
    assert from_file.model.nu == from_spec.model.nu == 2
    broken = tmp_path / "broken.xml"
    broken.write_text("<mujoco><worldbody><geom size='1'></worldbody></mujoco>")
    with pytest.raises(MJCFError, match=f"could not parse the MJCF file {broken}"):
        MujocoBody(broken, ["hinge"])


def test_broken_mjcf_reports_mujoco_message():
    with pytest.raises(MJCFError, match="(?s)could not parse the MJCF XML string.*XML_ERROR"):
        MujocoBody("<mujoco><worldbody><geom size='1'></worldbody></mujoco>", ["hinge"])
    with pytest.raises(MJCFError, match="(?s)could not compile.*size 0 must be positive"):
        MujocoBody("<mujoco><worldbody><body><joint name='h'/><geom size='0'/></body></worldbody></mujoco>", ["h"])
    with pytest.raises(FileNotFoundError):
        MujocoBody("/nonexistent/model.xml", ["h"])


@pytest.mark.parametrize("backend", ["batch", "loop"])
def test_divergence_raises_naming_the_batch_elements(backend):
    # element 0 has zero stiffness (k0 + tanh(-20) = 0), element 1 a stiffness far beyond the step
    body = MujocoBody(HINGE, ["hinge"], batch_size=2, stiffness_scale=1e8, damping=0.0, timestep=0.01, backend=backend)
    command = torch.tensor([[-20.0, -20.0], [20.0, 20.0]])
    for _ in range(2):  # MuJoCo resets a diverged simulation; a second divergence is caught too
        with pytest.raises(BodyUnstableError, match=r"batch elements \[1\]") as err:
            for _ in range(50):
                body.advance(command, 0.1)
        assert err.value.indices == (1,)
    body.advance(torch.full((2, 2), -20.0), 0.1)  # both soft: it runs on


def test_bad_advance_arguments():
    body = MujocoBody(HINGE, ["hinge"], batch_size=2, timestep=0.002)
    with pytest.raises(ValueError, match="whole number of physics steps"):
        body.advance(torch.zeros(2, 2), 0.003)
    with pytest.raises(ValueError, match=r"expected \(2, 2\)"):
        body.advance(torch.zeros(1, 2), 0.002)
    with pytest.raises(ValueError, match=r"not finite in batch elements \[1\]"):
        body.advance(torch.tensor([[0.0, 0.0], [math.nan, 0.0]]), 0.002)


# ---------------------------------------------------------------------------- dm_control suite
@pytest.mark.parametrize("domain, task, n_muscles", [("swimmer", "swimmer6", 10), ("quadruped", "walk", 32)])
def test_suite_models_load_and_step(domain, task, n_muscles):
    body = suite_body(domain, task, batch=2)
    assert body.n_muscles == n_muscles
    steps = round(CONTROL_DT / body.physics_dt)
    for k in range(10):
        body.advance(torch.full((2, n_muscles), math.sin(k)), steps * body.physics_dt)
    obs = body.observe()
    assert all(torch.isfinite(v).all() for v in obs.values())
    assert obs["ib"].shape == (2, n_muscles)


# ---------------------------------------------------------------------------- rendering
def test_render_frame_is_not_blank(tmp_path):
    body = swimmer_body(batch=2)
    try:
        mujoco.Renderer(body.model, height=16, width=16).close()
    except Exception as err:  # noqa: BLE001 - any GL failure means no backend on this machine
        pytest.skip(f"no OpenGL backend could be created (MUJOCO_GL): {err}")
    with body:
        frame = body.render(index=1, width=160, height=120, camera="top")
        assert frame.shape == (120, 160, 3) and frame.dtype == np.uint8
        assert frame.std() > 0
        path = write_video(tmp_path / "swim.mp4", [frame, body.render(index=0, width=160, height=120)], fps=10)
        # a trail of fin-tip positions (Figure 13) changes the picture; without effects it renders faster
        tips = body.site_positions([f"fin_tip_{i}" for i in range(3)])[1]
        trail = tips[:1] + np.linspace(0, 0.1, 20)[:, None] * np.array([1.0, 0.0, 0.0])
        plain = body.render(index=1, width=160, height=120, camera="top", effects=False)
        traced = body.render(index=1, width=160, height=120, camera="top", trails=[trail], effects=False)
        assert (plain != traced).any(axis=-1).sum() > 20
    assert path.stat().st_size > 0
