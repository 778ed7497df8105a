"""dm_control suite models (swimmer, quadruped, ...) driven by muscle pairs through :class:`MujocoBody`.

These are *not* the paper's bodies (sections 4.5-4.6; see :mod:`bodies.swimmer` and
:mod:`bodies.quadruped`): dm_control's ``swimmer6`` is an eel of six links and its ``quadruped`` a
107 kg robot with three-segment legs coupled by tendons. They are offered to run the same neural
architecture on other, well known bodies. The suite's own actuators are removed and every hinge
or slide joint below the top-level body gets an antagonistic muscle pair (the root joints, which
tie the body to the world, are skipped).

Each pair is as strong as the suite's motor it replaces (:func:`motor_stiffness`): ``s = tau_max /
(2 r)``, the motor's largest torque over twice the pair's rest angle (a pair at rest pulls with
``2 s r`` at most), so a body is driven without a scale chosen for it; a domain whose actuators are
not torque motors on its joints takes :data:`SUITE_STIFFNESS_SCALE`'s value.
"""

from __future__ import annotations

import importlib
from collections.abc import Sequence

import mujoco
import numpy as np
from dm_control import mjcf
from dm_control.suite import common

from .mujoco import MujocoBody, MuscleMap, MuscleSpec
from .mujoco.muscles import DEFAULT_REST_ANGLE

__all__ = ["SUITE_STIFFNESS_SCALE", "motor_stiffness", "muscle_joints", "suite_xml", "suite_model", "suite_body"]

#: Default stiffness scales (N m / rad per unit stiffness). The swimmer's motors give at most
#: 5e-4 N m, which a pair on its +/-60 degree joints (r = 1.05 rad) reaches at ``2 s r``. The
#: quadruped's yaw servos have a gain of 1000 N m / rad, but its 5 ms step under RK4 diverges
#: above about a tenth of that (``2 s`` is a pair's stiffness at rest). The fish's actuators are
#: position servos (``kp`` 5e-4 N m / rad on its tail): a pair at rest (``2 s``) matches it at 2.5e-4. Other
#: domains take :func:`motor_stiffness` (1 on a joint without a torque motor).
SUITE_STIFFNESS_SCALE = {"swimmer": 2.4e-4, "quadruped": 50.0, "fish": 2.5e-4}
_QUADRUPED_TASKS = {
    "walk": {"floor_size": 20 * 0.5},
    "run": {"floor_size": 20 * 5},
    "escape": {"floor_size": 40, "terrain": True, "rangefinders": True},
    "fetch": {"walls_and_ball": True},
}


def suite_xml(domain: str, task: str) -> tuple[str, dict[str, bytes]]:
    """The MJCF XML and assets of dm_control suite's ``domain``/``task`` (as its loader builds them).

    ``swimmer`` takes tasks ``swimmer<N>`` (N links, e.g. ``swimmer6``); ``quadruped`` takes
    ``walk``, ``run``, ``escape`` (its terrain stays flat: the task fills it at each episode) and
    ``fetch``; other domains use their module's ``get_model_and_assets()``.
    """
    if domain == "swimmer":
        if not (task.startswith("swimmer") and task[7:].isdigit()):
            raise ValueError(f"swimmer tasks are 'swimmer<N>' (e.g. 'swimmer6'), got {task!r}")
        xml, assets = importlib.import_module("dm_control.suite.swimmer").get_model_and_assets(int(task[7:]))
    elif domain == "quadruped":
        if task not in _QUADRUPED_TASKS:
            raise ValueError(f"quadruped tasks: {sorted(_QUADRUPED_TASKS)}, got {task!r}")
        xml = importlib.import_module("dm_control.suite.quadruped").make_model(**_QUADRUPED_TASKS[task])
        assets = common.ASSETS
    else:
        try:
            module = importlib.import_module(f"dm_control.suite.{domain}")
        except ImportError as err:
            raise ValueError(f"dm_control.suite has no domain {domain!r}") from err
        xml, assets = module.get_model_and_assets()
    return (xml.decode() if isinstance(xml, bytes) else xml), dict(assets)


def muscle_joints(model: mujoco.MjModel) -> list[str]:
    """The joints that get a muscle pair: every hinge or slide joint of a body below the top level
    (the joints of a body attached to the world tie it to the world: its root)."""
    return [
        model.joint(j).name
        for j in range(model.njnt)
        if int(model.jnt_type[j]) in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
        and model.body_parentid[model.jnt_bodyid[j]] != 0
    ]


def motor_stiffness(model: mujoco.MjModel, joint: str) -> float | None:
    """The stiffness scale (N m / rad per unit stiffness) of a pair as strong as the torque motor
    on ``joint``: ``|gear| max|ctrl| / (2 r)``, ``r`` the pair's rest angle (half the joint's
    range, :data:`~bodies.mujoco.muscles.DEFAULT_REST_ANGLE` without one); ``None`` when no
    motor (fixed unit gain, no bias) drives the joint alone."""
    j = model.joint(joint).id
    for a in range(model.nu):
        motor = (
            int(model.actuator_trntype[a]) == mujoco.mjtTrn.mjTRN_JOINT
            and int(model.actuator_trnid[a, 0]) == j
            and int(model.actuator_gaintype[a]) == mujoco.mjtGain.mjGAIN_FIXED
            and int(model.actuator_biastype[a]) == mujoco.mjtBias.mjBIAS_NONE
        )
        if motor:
            torque = (
                abs(model.actuator_gear[a, 0] * model.actuator_gainprm[a, 0])
                * np.abs(model.actuator_ctrlrange[a]).max()
            )
            lo, hi = model.jnt_range[j]
            rest = 0.5 * (hi - lo) if model.jnt_limited[j] and hi > lo else DEFAULT_REST_ANGLE
            return float(torque / (2 * rest))
    return None


def suite_model(
    domain: str,
    task: str,
    *,
    stiffness_scale: float | None = None,
    damping: float | None = None,
    joints: Sequence[str] | None = None,
) -> tuple[mjcf.RootElement, MuscleMap]:
    """The suite model without its actuators, and a muscle pair on each non-root hinge/slide joint
    (:func:`muscle_joints`; ``joints``: only those of them, in that order).

    ``stiffness_scale`` defaults to :data:`SUITE_STIFFNESS_SCALE`'s value for the domain, else to
    each joint's :func:`motor_stiffness` (1 without a motor); ``damping`` to a tenth of the
    pair's scale (N m s / rad); rest angles and neutral angles follow each joint's range
    (:class:`MuscleSpec`'s defaults).
    """
    xml, assets = suite_xml(domain, task)
    root = mjcf.from_xml_string(xml, assets=assets)
    original = mujoco.MjModel.from_xml_string(xml, assets)
    for actuator in root.find_all("actuator"):
        actuator.remove()
    compiled = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
    candidates = muscle_joints(compiled)
    chosen = candidates if joints is None else list(joints)
    unknown = [j for j in chosen if j not in candidates]
    if unknown:
        raise ValueError(f"{domain}: {unknown} are not non-root hinge or slide joints; those are {candidates}")
    pairs = []
    for joint in chosen:
        scale = stiffness_scale if stiffness_scale is not None else SUITE_STIFFNESS_SCALE.get(domain)
        if scale is None:
            scale = motor_stiffness(original, joint) or 1.0
        pairs.append(MuscleSpec(joint, stiffness_scale=scale, damping=0.1 * scale if damping is None else damping))
    return root, MuscleMap(tuple(pairs))


def suite_body(
    domain: str,
    task: str,
    batch: int = 1,
    *,
    stiffness_scale: float | None = None,
    damping: float | None = None,
    joints: Sequence[str] | None = None,
    **body_kwargs,
) -> MujocoBody:
    """:func:`suite_model` as a :class:`MujocoBody` of batch ``batch`` (``body_kwargs`` to it)."""
    root, muscles = suite_model(domain, task, stiffness_scale=stiffness_scale, damping=damping, joints=joints)
    return MujocoBody(root, muscles, batch_size=batch, **body_kwargs)
