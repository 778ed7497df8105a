"""The paper's three-fin swimmer (Shim & Husbands 2015, section 4.5.1, Figures 10 and 13-15), in MuJoCo.

A central disc carries ``n_arms`` arms at equal angles, each on a hinge (z axis) driven by an
antagonistic pair of torsional muscles (:class:`~bodies.mujoco.MujocoBody`); each arm ends in
a thin rigid fin plate on a passive hinge with a torsional spring and damper ("a non-linear damped
torsional spring": here MuJoCo's linear spring plus the fluid's quadratic forces). Root joints
(slide x, slide y, hinge z) keep the motion in the x-y plane ("effectively 2D dynamics"). The
water is MuJoCo's ellipsoid fluid model (density 1000 kg/m^3, viscosity 0.0009 Pa s), gravity
is off. The Ib signal of an arm's pair is its fin's bending angle, with opposite signs to the two
muscles (section 4.5.1; which gets which: :data:`FIN_IB_SIGN`).

Default dimensions (all parameters of :func:`three_fin_swimmer`): disc radius 5 cm, 2 cm thick;
arms 10 cm long, 8 mm in radius; fins 8 cm long, 5 cm high, 4 mm thick; every part at the
density of water (1000 kg/m^3), 0.27 kg in all.
"""

from __future__ import annotations

import math

from dm_control import mjcf

from .mujoco import MujocoBody, MuscleMap, MuscleSpec, add_checker_floor

__all__ = ["FIN_IB_SIGN", "three_fin_swimmer", "swimmer_muscles", "swimmer_body"]

#: Which CPG of an arm gets which sign of the fin's bending angle (section 4.5.1: "fed, with
#: opposite signs, to the sensor adaptation modules of the corresponding pair of CPGs"; the paper
#: does not say which): -1 feeds the flexor +angle and the extensor -angle. With the SAM's
#: autogenic Ib sign (PaperConfig.ib_sign = -1) the flexor's CPG then receives minus the angle,
#: as eq (4) printed (+S^Ib) would with the fin angle read as the load on the flexor (+1). The
#: choice shapes the swimmer's landscape: over 120 s, 8 basic systems (no learning) settled at
#: E = 0.13-0.71 (median 0.49) with -1, against E = 0.03-0.09 (a turning, nearly travelling-wave
#: pattern) with +1 and 0.07-0.4 without the fin signal (E = 1: the hand-set gait).
FIN_IB_SIGN = -1.0


def three_fin_swimmer(
    n_arms: int = 3,
    *,
    body_radius: float = 0.05,
    body_thickness: float = 0.02,
    arm_length: float = 0.10,
    arm_radius: float = 0.008,
    fin_length: float = 0.08,
    fin_height: float = 0.05,
    fin_thickness: float = 0.004,
    fin_stiffness: float = 0.02,
    fin_damping: float = 2e-4,
    part_density: float = 1000.0,
    fluid_density: float = 1000.0,
    fluid_viscosity: float = 0.0009,
    timestep: float = 0.001,
) -> mjcf.RootElement:
    """The finned swimmer of section 4.5.1 with ``n_arms`` arms, as an MJCF model.

    Lengths in m, ``fin_stiffness`` in N m / rad, ``fin_damping`` in N m s / rad, densities in
    kg/m^3, ``fluid_viscosity`` in Pa s. ``fluid_density = fluid_viscosity = 0`` switches the
    water off. ``timestep`` defaults to the paper's 1 ms RK4 step (section 4.1): with the water
    off, RK4's error lets the centre of mass creep by about 5e-4 m in 20 s of strong driving at
    1 ms, 1.3e-2 m at 2 ms (fourth order in the step).

    Joints: ``root_x``, ``root_y``, ``root_yaw`` (the plane), ``arm_<i>`` (muscles) and ``fin_<i>``
    (passive); arm ``i`` points at angle ``2 pi i / n_arms`` from the x axis. Sites ``fin_tip_<i>``
    mark the fin tips (Figure 13's traces); camera ``top`` follows the body.
    """
    if n_arms < 1:
        raise ValueError(f"n_arms must be at least 1, got {n_arms}")
    root = mjcf.RootElement(model=f"finned_swimmer_{n_arms}")
    root.compiler.angle = "radian"
    root.option.timestep = timestep
    root.option.integrator = "RK4"
    root.option.gravity = (0, 0, 0)
    root.option.density = fluid_density
    root.option.viscosity = fluid_viscosity
    root.option.flag.contact = "disable"
    root.default.geom.fluidshape = "ellipsoid"
    root.default.geom.density = part_density
    # the sea floor, for the eye only (no contacts, and the fluid acts on moving bodies only)
    add_checker_floor(root, (0.1, 0.2, 0.3), (0.2, 0.3, 0.4), repeat=50, size=5, light_height=3, pos=(0, 0, -0.2))

    torso = root.worldbody.add("body", name="torso")
    torso.add("camera", name="top", mode="trackcom", pos=(0, 0, 0.8), xyaxes=(1, 0, 0, 0, 1, 0))
    torso.add("joint", name="root_x", type="slide", axis=(1, 0, 0))
    torso.add("joint", name="root_y", type="slide", axis=(0, 1, 0))
    torso.add("joint", name="root_yaw", type="hinge", axis=(0, 0, 1))
    torso.add("geom", name="torso", type="cylinder", size=(body_radius, body_thickness / 2), rgba=(0.8, 0.6, 0.2, 1))
    for i in range(n_arms):
        angle = 2 * math.pi * i / n_arms
        arm = torso.add(
            "body",
            name=f"arm_{i}",
            pos=(body_radius * math.cos(angle), body_radius * math.sin(angle), 0),
            euler=(0, 0, angle),
        )
        arm.add("joint", name=f"arm_{i}", type="hinge", axis=(0, 0, 1))
        arm.add("geom", name=f"arm_{i}", type="capsule", fromto=(0, 0, 0, arm_length, 0, 0), size=(arm_radius,))
        fin = arm.add("body", name=f"fin_{i}", pos=(arm_length, 0, 0))
        fin.add("joint", name=f"fin_{i}", type="hinge", axis=(0, 0, 1), stiffness=fin_stiffness, damping=fin_damping)
        fin.add(
            "geom",
            name=f"fin_{i}",
            type="box",
            pos=(fin_length / 2, 0, 0),
            size=(fin_length / 2, fin_thickness / 2, fin_height / 2),
            rgba=(0.2, 0.7, 0.9, 1),
        )
        fin.add("site", name=f"fin_tip_{i}", pos=(fin_length, 0, 0), size=(0.005,))
    return root


def swimmer_muscles(
    n_arms: int = 3,
    *,
    rest_angle: float = 0.6,
    stiffness_scale: float = 0.3,
    damping: float = 0.01,
    fin_ib_sign: float = FIN_IB_SIGN,
) -> MuscleMap:
    """A muscle pair on each arm hinge, whose Ib signal is the fin's bending angle (section 4.5.1).

    ``rest_angle`` (rad) is also the largest arm swing the pair can hold (Figure 10's caption);
    ``stiffness_scale`` is in N m / rad per unit stiffness, ``damping`` in N m s / rad;
    ``fin_ib_sign`` is the pairs' :attr:`~bodies.mujoco.MuscleSpec.ib_joint_sign` (see
    :data:`FIN_IB_SIGN`).
    """
    return MuscleMap(
        tuple(
            MuscleSpec(
                f"arm_{i}",
                rest_angle=rest_angle,
                neutral=0.0,
                stiffness_scale=stiffness_scale,
                damping=damping,
                ib_joint=f"fin_{i}",
                ib_joint_sign=fin_ib_sign,
            )
            for i in range(n_arms)
        )
    )


def swimmer_body(
    batch: int = 1,
    n_arms: int = 3,
    *,
    rest_angle: float = 0.6,
    stiffness_scale: float = 0.3,
    damping: float = 0.01,
    fin_ib_sign: float = FIN_IB_SIGN,
    body_kwargs: dict | None = None,
    **model_kwargs,
) -> MujocoBody:
    """The ``n_arms``-arm swimmer as a :class:`MujocoBody` of ``2 n_arms`` muscles and batch ``batch``.

    ``model_kwargs`` go to :func:`three_fin_swimmer`, ``body_kwargs`` to :class:`MujocoBody`
    (``timestep``, ``integrator``, ``k0``, ``nthread``, ...).
    """
    muscles = swimmer_muscles(
        n_arms, rest_angle=rest_angle, stiffness_scale=stiffness_scale, damping=damping, fin_ib_sign=fin_ib_sign
    )
    return MujocoBody(three_fin_swimmer(n_arms, **model_kwargs), muscles, batch_size=batch, **(body_kwargs or {}))
