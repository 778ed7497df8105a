"""The robots of the paper's sections 4.5-4.6 and a zoo of dm_control suite bodies in one table,
loaded by name as dm_control's suite loads a domain: ``load_robot("swimmer")``,
``load_robot("quadruped")``, ``load_robot("suite_cheetah")``. A new robot is one :class:`Robot`
entry of :data:`ROBOTS`; a study given a :class:`Robot` runs any other too.

The suite bodies (:data:`SUITE_ROBOTS`, :func:`suite_robot`) are nobody's tuning for the paper's
architecture: each is the suite's MJCF with its actuators replaced by a muscle pair on every
non-root hinge or slide joint (:func:`bodies.suite.suite_model`), each pair as strong as the motor
it replaces. They have no hand-set gait: their :attr:`Robot.gait_phases` is an untuned travelling
wave along the muscle order (what :func:`~neurobody.experiments.robot_engine.calibrate` would
measure), and the zoo (:mod:`~neurobody.experiments.zoo`) gives them no calibration at all.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from bodies.mujoco import MujocoBody
from bodies.quadruped import LEGS, quadruped_body
from bodies.suite import suite_body
from bodies.swimmer import swimmer_body

__all__ = [
    "QUADRUPED",
    "ROBOTS",
    "SUITE_ROBOTS",
    "SWIMMER",
    "Robot",
    "load_robot",
    "pair_phases",
    "suite_robot",
    "trot_phases",
]


@dataclass(frozen=True)
class Robot:
    """What a study needs to know about its robot.

    Attributes:
        name: e.g. ``"swimmer"``.
        make_body: ``make_body(batch)`` -> a :class:`~bodies.mujoco.MujocoBody`.
        limb_names: the limbs, in order (Figure 11's limbs 1, 2, 3, ...).
        limb_muscles: each limb's first muscle; its CPG gives the limb's phase.
        gait_phases: the hand-set gait's CPG phases, one per muscle (rad).
        gait: a description of the hand-set gait.
        sites: the sites whose trails Figures 13 and 16 draw (fin tips, feet).
        second_joints: the passive joints of Figure 15's second panel (the fins); empty: that
            panel shows the muscle tensions (the body's Ib signal, Figure 16).
        camera: the camera the frames are rendered from.
        tau: the default CPG time constant (s).
        snapshot_figure: the file name of the snapshot figure.
    """

    name: str
    make_body: Callable[[int], MujocoBody]
    limb_names: tuple[str, ...]
    limb_muscles: tuple[int, ...]
    gait_phases: tuple[float, ...]
    gait: str
    sites: tuple[str, ...]
    second_joints: tuple[str, ...]
    camera: str
    tau: float
    snapshot_figure: str

    def time_constant(self, tau: float | None) -> float:
        """The CPG time constant of a study: ``tau`` when given, else the robot's."""
        return tau if tau is not None else self.tau


def pair_phases(pair_phase: Sequence[float]) -> tuple[float, ...]:
    """CPG phases of antagonistic pairs: each pair's flexor at ``pair_phase[i]``, its extensor in
    antiphase (muscles ``2i`` and ``2i + 1`` of :class:`~bodies.mujoco.MuscleMap`)."""
    return tuple(float(p + k * math.pi) for p in pair_phase for k in (0, 1))


def trot_phases() -> tuple[float, ...]:
    """The hand-set trot's CPG phases: diagonal pairs (front left with back right) in phase, the
    other pair in antiphase; a leg's horizontal hip swings it forward (the flexor or, on the left
    side, where the joint's sign is reversed, the extensor) a quarter period after its lift."""
    swing, lift = [], []
    for leg, azimuth in LEGS.items():
        phase = 0.0 if leg in ("front_left", "back_right") else math.pi
        swing.append(phase + (0.0 if math.sin(azimuth) < 0 else math.pi))
        lift.append(phase + math.pi / 2)
    return pair_phases(swing + lift)


SWIMMER = Robot(
    name="swimmer",
    make_body=lambda batch: swimmer_body(batch=batch),
    limb_names=("arm 1", "arm 2", "arm 3"),
    limb_muscles=(0, 2, 4),
    gait_phases=pair_phases((0.0, math.pi, math.pi)),
    gait="arm phases (0, pi, pi), flexor and extensor of each arm in antiphase (shared/BODIES.md)",
    sites=("fin_tip_0", "fin_tip_1", "fin_tip_2"),
    second_joints=("fin_0", "fin_1", "fin_2"),
    camera="top",
    tau=0.2,
    snapshot_figure="fig13_best_snapshots.png",
)

QUADRUPED = Robot(
    name="quadruped",
    make_body=lambda batch: quadruped_body(batch=batch),
    limb_names=tuple(leg.replace("_", " ") for leg in LEGS),
    limb_muscles=(0, 2, 4, 6),
    gait_phases=trot_phases(),
    gait="trot: diagonal legs in phase, each lift a quarter period ahead of the forward swing",
    sites=tuple(f"foot_{leg}" for leg in LEGS),
    second_joints=(),
    camera="side",
    tau=0.2,
    snapshot_figure="fig16_best_snapshots.png",
)


def suite_robot(
    domain: str,
    task: str,
    camera: str,
    sites: Sequence[str] = (),
    name: str | None = None,
    body: Mapping[str, Any] | None = None,
) -> Robot:
    """dm_control suite's ``domain``/``task`` as a :class:`Robot` named ``name`` (default
    ``"suite_<domain>"``): a limb per muscle pair (the pair's joint), rendered from ``camera``
    with the trails of ``sites``, tau = 0.2 s as the paper's robots; ``body``: keywords of
    :func:`~bodies.suite.suite_body` (a per-body setting: the physics step, a stiffness scale)."""
    options = dict(body or {})
    probe = suite_body(domain, task, batch=1, **options)
    joints = [p.joint for p in probe.muscle_map]
    probe.close()
    pairs = len(joints)
    return Robot(
        name=name or f"suite_{domain}",
        make_body=lambda batch: suite_body(domain, task, batch=batch, **options),
        limb_names=tuple(joints),
        limb_muscles=tuple(range(0, 2 * pairs, 2)),
        gait_phases=pair_phases([2 * math.pi * i / pairs for i in range(pairs)]),
        gait=f"none: dm_control {domain}/{task}, an untuned travelling wave along its {pairs} pairs",
        sites=tuple(sites),
        second_joints=(),
        camera=camera,
        tau=0.2,
        snapshot_figure="best_snapshots.png",
    )


#: The dm_control suite bodies of the zoo: (domain, task, camera, sites, per-body keywords of
#: :func:`~bodies.suite.suite_body`). The fish's fins are so light that eq (15)'s muscle damping
#: (a tenth of the stiffness scale) diverges at its 4 ms step: it runs at 1 ms. The quadruped's
#: pitch, knee and ankle are tied by fixed tendons (its ``coupling_*``, ``lift_*``, ``extend_*``);
#: a pair on each of them fights that coupling and the body gains energy (the zoo measured speeds
#: of 4-40 m/s for its 107 kg, ``docs/zoo.md``), so ``suite_quadruped_yaw`` muscles only the hip
#: yaws, the joints no tendon couples. Left out: acrobot,
#: finger and reacher have a fixed base (no locomotion: the speed performance of eqs 24-25 is
#: zero for any periodic motion, and their single joint to the world is a root joint here).
SUITE_ROBOTS: dict[str, tuple[str, str, str, tuple[str, ...], dict[str, Any]]] = {
    "suite_cheetah": ("cheetah", "run", "side", (), {}),
    "suite_walker": ("walker", "walk", "side", (), {}),
    "suite_hopper": ("hopper", "hop", "cam0", ("touch_toe",), {}),
    "suite_fish": ("fish", "swim", "tracking_top", ("torso",), {"timestep": 0.001}),
    "suite_swimmer6": ("swimmer", "swimmer6", "tracking1", ("head",), {}),
    "suite_quadruped": ("quadruped", "walk", "x", (), {}),
    "suite_quadruped_yaw": (
        "quadruped",
        "walk",
        "x",
        (),
        {"joints": tuple(f"yaw_{leg}" for leg in ("front_left", "front_right", "back_right", "back_left"))},
    ),
}

#: The paper's robots by name (the suite bodies are built when first loaded: :func:`load_robot`).
ROBOTS: dict[str, Robot] = {r.name: r for r in (SWIMMER, QUADRUPED)}


def load_robot(name: str) -> Robot:
    """The robot registered as ``name``: one of :data:`ROBOTS` or of :data:`SUITE_ROBOTS` (built
    by :func:`suite_robot` on first use, then kept in :data:`ROBOTS`)."""
    if name not in ROBOTS and name in SUITE_ROBOTS:
        domain, task, camera, sites, body = SUITE_ROBOTS[name]
        ROBOTS[name] = suite_robot(domain, task, camera, sites, name=name, body=body)
    try:
        return ROBOTS[name]
    except KeyError:
        known = ", ".join(list(ROBOTS) + [n for n in SUITE_ROBOTS if n not in ROBOTS])
        raise ValueError(f"no robot named {name!r}; the robots are {known}") from None
