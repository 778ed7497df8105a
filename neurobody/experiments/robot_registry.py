"""The robots of the paper's sections 4.5-4.6 in one table, loaded by name as dm_control's suite
loads a domain: ``load_robot("swimmer")``, ``load_robot("quadruped")``. A new robot is one
:class:`Robot` entry of :data:`ROBOTS`; a study given a :class:`Robot` runs any other too.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from bodies.mujoco import MujocoBody
from bodies.quadruped import LEGS, quadruped_body
from bodies.swimmer import swimmer_body

__all__ = ["QUADRUPED", "ROBOTS", "SWIMMER", "Robot", "load_robot", "pair_phases", "trot_phases"]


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

#: The robots by name.
ROBOTS: dict[str, Robot] = {r.name: r for r in (SWIMMER, QUADRUPED)}


def load_robot(name: str) -> Robot:
    """The robot registered as ``name`` (one of :data:`ROBOTS`)."""
    try:
        return ROBOTS[name]
    except KeyError:
        raise ValueError(f"no robot named {name!r}; the robots are {', '.join(ROBOTS)}") from None
