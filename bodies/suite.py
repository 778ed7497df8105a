"""dm_control suite models (swimmer, quadruped, ...) driven by muscle pairs through :class:`MujocoBody`.

These are *not* the paper's bodies (sections 4.5-4.6; see :mod:`bodies.swimmer` and
:mod:`bodies.quadruped`): dm_control's ``swimmer6`` is an eel of six links and its ``quadruped`` a
107 kg robot with three-segment legs coupled by tendons. They are offered to run the same neural
architecture on other, well known bodies. The suite's own actuators are removed and every hinge
or slide joint below the top-level body gets an antagonistic muscle pair (the root joints, which
tie the body to the world, are skipped).
"""

from __future__ import annotations

import importlib

import mujoco
from dm_control import mjcf
from dm_control.suite import common

from .mujoco import MujocoBody, MuscleMap, MuscleSpec

__all__ = ["SUITE_STIFFNESS_SCALE", "suite_xml", "suite_model", "suite_body"]

#: Default stiffness scales (N m / rad per unit stiffness). The swimmer's motors give at most
#: 5e-4 N m, which a pair on its +/-60 degree joints (r = 1.05 rad) reaches at ``2 s r``. The
#: quadruped's yaw servos have a gain of 1000 N m / rad, but its 5 ms step under RK4 diverges
#: above about a tenth of that (``2 s`` is a pair's stiffness at rest). Other domains take 1.
SUITE_STIFFNESS_SCALE = {"swimmer": 2.4e-4, "quadruped": 50.0}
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


def suite_model(
    domain: str, task: str, *, stiffness_scale: float | None = None, damping: float | None = None
) -> tuple[mjcf.RootElement, MuscleMap]:
    """The suite model without its actuators, and a muscle pair on each non-root hinge/slide joint.

    ``stiffness_scale`` defaults to :data:`SUITE_STIFFNESS_SCALE` (1 for other domains),
    ``damping`` to a tenth of it (N m s / rad); rest angles and neutral angles follow each joint's
    range (:class:`MuscleSpec`'s defaults).
    """
    xml, assets = suite_xml(domain, task)
    root = mjcf.from_xml_string(xml, assets=assets)
    for actuator in root.find_all("actuator"):
        actuator.remove()
    compiled = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
    scale = SUITE_STIFFNESS_SCALE.get(domain, 1.0) if stiffness_scale is None else stiffness_scale
    damping = 0.1 * scale if damping is None else damping
    joints = [
        compiled.joint(j).name
        for j in range(compiled.njnt)
        if int(compiled.jnt_type[j]) in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
        and compiled.body_parentid[compiled.jnt_bodyid[j]] != 0
    ]
    return root, MuscleMap(tuple(MuscleSpec(j, stiffness_scale=scale, damping=damping) for j in joints))


def suite_body(domain: str, task: str, batch: int = 1, **body_kwargs) -> MujocoBody:
    """:func:`suite_model` as a :class:`MujocoBody` of batch ``batch`` (``body_kwargs`` to it)."""
    root, muscles = suite_model(domain, task)
    return MujocoBody(root, muscles, batch_size=batch, **body_kwargs)
