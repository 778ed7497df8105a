"""The paper's simple quadruped (Shim & Husbands 2015, section 4.6, Figures 10 and 16), in MuJoCo.

A spherical torso carries four legs; each leg hangs from a horizontal hip joint (a hinge about the
vertical axis: the leg swings fore and aft) and a vertical hip joint below it (a hinge about the
horizontal axis across the leg: the leg lifts sideways and up), each driven by an antagonistic
muscle pair, 8 joints and 16 muscles (:class:`~bodies.mujoco.MujocoBody`). It stands on a
flat floor with friction; the Ib signal is the muscle tension (eq 4, "muscle force sensors").

Default dimensions (parameters of :func:`simple_quadruped`; the paper's are in its supplementary
material, not available here): torso a sphere of radius 12 cm and 6.5 kg; legs at 45 degrees from
the body axes, each a 4 cm hip link and a leg (capsules of radius 2 cm at 1000 kg/m^3) reaching
8 cm outwards and 22 cm down to a foot sphere of radius 2.5 cm; 8.4 kg in all. The torso's centre
stands 24.5 cm high, the centre of mass 22 cm. Joint armature 0.01 kg m^2 keeps the light legs
stable under RK4 at the 2 ms step (without it a trot diverged within a second). The body parts
collide with the floor only. Legs are named ``front_left``, ``front_right``, ``back_left`` and
``back_right``; the body faces +x.
"""

from __future__ import annotations

import math

from dm_control import mjcf

from .mujoco import MujocoBody, MuscleMap, add_checker_floor

__all__ = ["LEGS", "simple_quadruped", "quadruped_muscles", "quadruped_body"]

#: Leg names and their azimuths (rad) around the torso.
LEGS = {
    "front_left": math.pi / 4,
    "front_right": -math.pi / 4,
    "back_left": 3 * math.pi / 4,
    "back_right": -3 * math.pi / 4,
}


def simple_quadruped(
    *,
    torso_radius: float = 0.12,
    torso_mass: float = 6.5,
    hip_length: float = 0.04,
    leg_reach: float = 0.08,
    leg_drop: float = 0.22,
    leg_radius: float = 0.02,
    foot_radius: float = 0.025,
    leg_density: float = 1000.0,
    friction: float = 1.0,
    joint_damping: float = 0.0,
    armature: float = 0.01,
    timestep: float = 0.002,
) -> mjcf.RootElement:
    """The quadruped of section 4.6 as an MJCF model (lengths in m, masses in kg).

    Joints: a free ``root`` and per leg ``hip_h_<leg>`` (horizontal movement, axis z) and
    ``hip_v_<leg>`` (vertical movement; a positive angle lifts the foot). ``friction`` is the
    sliding friction of feet and floor; ``joint_damping`` (N m s / rad) and ``armature``
    (kg m^2) apply to every hinge. ``timestep`` is 2 ms, twice the paper's RK4 step (section
    4.1): on the ground the integrator's drift does not show, and 1 ms costs twice the time.
    Cameras ``side`` and ``top`` follow the body; sites ``foot_<leg>`` mark the soles (Figure
    16's foot traces).
    """
    root = mjcf.RootElement(model="simple_quadruped")
    root.compiler.angle = "radian"
    root.option.timestep = timestep
    root.option.integrator = "RK4"
    root.default.geom.friction = (friction, 0.005, 0.0001)
    root.default.joint.damping = joint_damping
    root.default.joint.armature = armature
    # the body's parts collide with the floor only (contype 0 against the floor's conaffinity 1)
    root.default.geom.contype = 0
    root.default.geom.conaffinity = 1
    add_checker_floor(root, (0.2, 0.3, 0.4), (0.1, 0.2, 0.3), repeat=20, size=20, light_height=4, contype=1)

    height = leg_drop + foot_radius
    torso = root.worldbody.add("body", name="torso", pos=(0, 0, height))
    torso.add("camera", name="side", mode="trackcom", pos=(0, -1.5, 0.3), xyaxes=(1, 0, 0, 0, 0.2, 1))
    torso.add("camera", name="top", mode="trackcom", pos=(0, 0, 2.0), xyaxes=(1, 0, 0, 0, 1, 0))
    torso.add("freejoint", name="root")
    torso.add("geom", name="torso", type="sphere", size=(torso_radius,), mass=torso_mass, rgba=(0.8, 0.6, 0.2, 1))
    torso.add(
        "geom", name="nose", type="sphere", size=(0.02,), pos=(torso_radius, 0, 0), mass=0, rgba=(0.9, 0.1, 0.1, 1)
    )
    for leg, azimuth in LEGS.items():
        hip = torso.add(
            "body",
            name=f"hip_{leg}",
            pos=(torso_radius * math.cos(azimuth), torso_radius * math.sin(azimuth), 0),
            euler=(0, 0, azimuth),
        )
        hip.add("joint", name=f"hip_h_{leg}", type="hinge", axis=(0, 0, 1))
        hip.add(
            "geom",
            name=f"hip_{leg}",
            type="capsule",
            fromto=(0, 0, 0, hip_length, 0, 0),
            size=(leg_radius,),
            density=leg_density,
        )
        thigh = hip.add("body", name=f"leg_{leg}", pos=(hip_length, 0, 0))
        thigh.add("joint", name=f"hip_v_{leg}", type="hinge", axis=(0, -1, 0))
        thigh.add(
            "geom",
            name=f"leg_{leg}",
            type="capsule",
            fromto=(0, 0, 0, leg_reach, 0, -leg_drop),
            size=(leg_radius,),
            density=leg_density,
        )
        thigh.add(
            "geom",
            name=f"foot_{leg}",
            type="sphere",
            pos=(leg_reach, 0, -leg_drop),
            size=(foot_radius,),
            density=leg_density,
            rgba=(0.2, 0.7, 0.9, 1),
        )
        thigh.add("site", name=f"foot_{leg}", pos=(leg_reach, 0, -leg_drop - foot_radius), size=(0.005,))
    return root


def quadruped_muscles(
    *,
    rest_angle: float = 0.4,
    stiffness_scale: float = 20.0,
    damping: float = 0.5,
) -> MuscleMap:
    """Muscle pairs on the 8 hip joints, horizontal joints first (``hip_h_*`` then ``hip_v_*``).

    ``rest_angle`` (rad) bounds the swing each pair can hold (Figure 10's caption);
    ``stiffness_scale`` in N m / rad per unit stiffness, ``damping`` in N m s / rad.
    """
    joints = [f"hip_{kind}_{leg}" for kind in ("h", "v") for leg in LEGS]
    return MuscleMap.from_joints(
        joints, rest_angle=rest_angle, neutral=0.0, stiffness_scale=stiffness_scale, damping=damping
    )


def quadruped_body(
    batch: int = 1,
    *,
    rest_angle: float = 0.4,
    stiffness_scale: float = 20.0,
    damping: float = 0.5,
    body_kwargs: dict | None = None,
    **model_kwargs,
) -> MujocoBody:
    """The quadruped as a :class:`MujocoBody` of 16 muscles and batch ``batch``.

    ``model_kwargs`` go to :func:`simple_quadruped`, ``body_kwargs`` to :class:`MujocoBody`.
    """
    muscles = quadruped_muscles(rest_angle=rest_angle, stiffness_scale=stiffness_scale, damping=damping)
    return MujocoBody(simple_quadruped(**model_kwargs), muscles, batch_size=batch, **(body_kwargs or {}))
