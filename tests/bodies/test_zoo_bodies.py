"""The zoo's bodies (neurobody.experiments.zoo): each builds from the registry, its muscle map is a
pair on each of its non-root hinges, each pair as strong as the motor it replaces, and it steps."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import torch

from bodies.suite import motor_stiffness, muscle_joints, suite_model, suite_xml
from neurobody.experiments.robot_registry import SUITE_ROBOTS, load_robot
from neurobody.experiments.zoo import ZOO_BODIES

CONTROL_DT = 0.02


def _hinges_below_root(model: mujoco.MjModel) -> list[str]:
    """The hinge and slide joints of bodies not attached to the world, found independently."""
    out = []
    for j in range(model.njnt):
        kind = int(model.jnt_type[j])
        body = model.jnt_bodyid[j]
        if (
            kind in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
            and model.body_parentid[body] > 0
        ):
            out.append(model.joint(j).name)
    return out


@pytest.mark.parametrize("name", ZOO_BODIES)
def test_zoo_body_builds_maps_its_hinges_and_steps(name):
    robot = load_robot(name)
    body = robot.make_body(2)
    try:
        joints = [p.joint for p in body.muscle_map]
        assert body.n_muscles == 2 * len(joints) == len(robot.gait_phases)
        assert set(robot.limb_muscles) <= set(range(0, body.n_muscles, 2))
        if name in SUITE_ROBOTS:
            assert robot.limb_muscles == tuple(range(0, body.n_muscles, 2))
            chosen = SUITE_ROBOTS[name][4].get("joints")
            hinges = _hinges_below_root(body.model)
            assert joints == (hinges if chosen is None else [j for j in hinges if j in chosen])
            assert robot.limb_names == tuple(joints)
        for j in joints:
            assert int(body.model.joint(j).type[0]) == mujoco.mjtJoint.mjJNT_HINGE
        steps = round(CONTROL_DT / body.physics_dt)
        start = body.observe()["com_pos"].clone()
        for k in range(10):
            body.advance(torch.full((2, body.n_muscles), math.sin(k)), steps * body.physics_dt)
        obs = body.observe()
        assert all(torch.isfinite(v).all() for v in obs.values())
        assert not torch.equal(obs["length"], start)  # the muscles moved the joints
    finally:
        body.close()


def test_pairs_are_as_strong_as_the_motors_they_replace():
    xml, assets = suite_xml("cheetah", "run")
    original = mujoco.MjModel.from_xml_string(xml, assets)
    _, muscles = suite_model("cheetah", "run")
    bthigh = next(p for p in muscles if p.joint == "bthigh")
    lo, hi = original.joint("bthigh").range
    # gear 120, ctrl in [-1, 1]: a pair at rest pulls 2 s r = 120 N m at most
    assert bthigh.stiffness_scale == pytest.approx(120 / (hi - lo))
    assert motor_stiffness(original, "rootx") is None  # a slide without a motor
    assert [p.joint for p in muscles] == muscle_joints(original)
    assert np.isclose(suite_model("cheetah", "run", stiffness_scale=2.0)[1].pairs[0].stiffness_scale, 2.0)


def test_a_chosen_joint_must_be_a_muscle_joint():
    with pytest.raises(ValueError, match="rootx"):
        suite_model("cheetah", "run", joints=["rootx"])


def test_unknown_robot_names_the_zoo():
    with pytest.raises(ValueError, match="suite_cheetah"):
        load_robot("no_such_body")
