"""Antagonistic muscle pairs on an MJCF model's joints (section 4.5.1, Figure 10, eqs 15-16).

:class:`MuscleMap` names the joints and :class:`MuscleSpec` each pair's parameters;
:func:`resolve_muscles` checks a map against a compiled model and fills in its defaults,
:func:`add_muscles` writes the pairs into an ``MjSpec`` as affine actuators, and
:class:`MuscleIndex` holds, one entry per muscle, the arrays that read the muscles from a
simulation's state (what every backend and the C library need, and nothing of the body).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field, replace

import mujoco
import numpy as np

__all__ = [
    "DEFAULT_REST_ANGLE",
    "MuscleIndex",
    "MuscleMap",
    "MuscleMapError",
    "MuscleSpec",
    "add_muscles",
    "default_root",
    "resolve_muscles",
]

#: Rest angle (rad, or m on a slide) of a muscle on a joint without a range.
DEFAULT_REST_ANGLE = 0.5

_MUSCLE_JOINTS = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
_JOINT_TYPE_NAMES = {0: "free", 1: "ball", 2: "slide", 3: "hinge"}


class MuscleMapError(ValueError):
    """A muscle map that does not fit the model (unknown joint, joint of the wrong type)."""


@dataclass(frozen=True)
class MuscleSpec:
    """One antagonistic muscle pair on a hinge or slide joint (section 4.5.1, Figure 10).

    Attributes:
        joint: the joint's name in the MJCF.
        rest_angle: the rest "length" ``r`` of both muscles (rad on a hinge, m on a slide);
            ``None`` takes half the joint's range, or :data:`DEFAULT_REST_ANGLE` without one, so
            that the pair can hold the joint anywhere in its range.
        neutral: the neutral angle ``theta_n`` where both muscles sit at ``2r``; ``None`` takes
            the middle of the joint's range, or its reference angle (``qpos0``) without one.
        stiffness_scale: ``s``, the torque per radian of one unit of the paper's stiffness ``k``;
            ``None`` takes the body's default.
        damping: the muscle damping ``c`` (eq 15), N m s / rad; ``None`` takes the body's default.
        ib_joint: if set, the pair's Ib signal is this joint's angle, fed with opposite signs to
            the two muscles (the swimmer's passive fin, section 4.5.1) instead of muscle tension.
        ib_joint_sign: which muscle gets which sign: the extensor's Ib is ``ib_joint_sign``
            times the angle, the flexor's its negative (+1: the flexor feels the angle that
            opposes its pull, as a load).
    """

    joint: str
    rest_angle: float | None = None
    neutral: float | None = None
    stiffness_scale: float | None = None
    damping: float | None = None
    ib_joint: str | None = None
    ib_joint_sign: float = 1.0


@dataclass(frozen=True)
class MuscleMap:
    """The joints that carry an antagonistic muscle pair, in muscle order.

    Pair ``i`` contributes muscles ``2i`` (the flexor, gear -1, whose length
    ``2r - (theta - theta_n)`` shortens as the joint angle grows) and ``2i + 1`` (the extensor,
    gear +1, length ``2r + (theta - theta_n)``).
    """

    pairs: tuple[MuscleSpec, ...] = field(default_factory=tuple)

    def __post_init__(self) -> None:
        pairs = tuple(p if isinstance(p, MuscleSpec) else MuscleSpec(str(p)) for p in self.pairs)
        joints = [p.joint for p in pairs]
        repeated = sorted({j for j in joints if joints.count(j) > 1})
        if repeated:
            raise MuscleMapError(f"joints named more than once in the muscle map: {repeated}")
        object.__setattr__(self, "pairs", pairs)

    @classmethod
    def from_joints(cls, joints: Iterable[str], **common: float | str | None) -> MuscleMap:
        """One pair on each joint, all sharing the :class:`MuscleSpec` fields in ``common``."""
        return cls(tuple(MuscleSpec(j, **common) for j in joints))

    def __iter__(self) -> Iterator[MuscleSpec]:
        return iter(self.pairs)

    def __len__(self) -> int:
        return len(self.pairs)

    @property
    def n_muscles(self) -> int:
        return 2 * len(self.pairs)

    @property
    def muscle_names(self) -> tuple[str, ...]:
        return tuple(f"{p.joint}_{side}" for p in self.pairs for side in ("flexor", "extensor"))


def resolve_muscles(
    base: mujoco.MjModel, muscle_map: MuscleMap, source: str, stiffness_scale: float, damping: float
) -> tuple[MuscleSpec, ...]:
    """Check ``muscle_map`` against the compiled model ``base`` (described by ``source``) and fill
    in every default of its specs (``stiffness_scale`` and ``damping`` where a spec has none).

    Raises:
        MuscleMapError: a joint the model lacks, or one that is neither a hinge nor a slide.
    """
    names = [base.joint(j).name for j in range(base.njnt)]
    types = {n: int(base.jnt_type[j]) for j, n in enumerate(names)}

    def check(joint: str, role: str) -> int:
        if joint not in types:
            listing = ", ".join(f"{n} ({_JOINT_TYPE_NAMES[t]})" for n, t in types.items()) or "none"
            raise MuscleMapError(f"{role} {joint!r} is not a joint of {source}; its joints: {listing}")
        if types[joint] not in (int(t) for t in _MUSCLE_JOINTS):
            raise MuscleMapError(
                f"{role} {joint!r} is a {_JOINT_TYPE_NAMES[types[joint]]} joint; "
                "a muscle pair needs a hinge or a slide joint"
            )
        return base.joint(joint).id

    pairs = []
    for p in muscle_map:
        j = check(p.joint, "muscle joint")
        if p.ib_joint is not None:
            check(p.ib_joint, "ib_joint")
        lo, hi = base.jnt_range[j]
        limited = bool(base.jnt_limited[j]) and hi > lo
        rest = p.rest_angle if p.rest_angle is not None else (0.5 * (hi - lo) if limited else DEFAULT_REST_ANGLE)
        neutral = (
            p.neutral if p.neutral is not None else (0.5 * (lo + hi) if limited else base.qpos0[base.jnt_qposadr[j]])
        )
        if not rest > 0:
            raise MuscleMapError(f"muscle pair on {p.joint!r}: rest_angle must be positive, got {rest}")
        pairs.append(
            replace(
                p,
                rest_angle=float(rest),
                neutral=float(neutral),
                stiffness_scale=float(stiffness_scale if p.stiffness_scale is None else p.stiffness_scale),
                damping=float(damping if p.damping is None else p.damping),
            )
        )
    return tuple(pairs)


def default_root(base: mujoco.MjModel, muscle_map: MuscleMap) -> str:
    """The top-level body that holds every muscle joint of ``muscle_map``.

    Raises:
        MuscleMapError: the joints lie under several top-level bodies.
    """
    roots = {int(base.body_rootid[base.jnt_bodyid[base.joint(p.joint).id]]) for p in muscle_map}
    if len(roots) != 1:
        names = sorted(base.body(r).name for r in roots)
        raise MuscleMapError(f"the muscle joints lie under several top-level bodies {names}; pass root_body")
    return base.body(roots.pop()).name


def add_muscles(spec: mujoco.MjSpec, muscle_map: MuscleMap, k0: float, root_body: str) -> None:
    """Two affine actuators per pair of the resolved ``muscle_map`` (eqs 15-16) and the
    centre-of-mass sensors of ``root_body``.

    For gear ``g = -1`` (flexor) or ``+1`` (extensor) MuJoCo's actuator length is ``g theta``,
    the muscle's ``L = 2r + g (theta - theta_n) = g theta + r + d`` with ``d = r - g theta_n``,
    so ``-s (k0 + u) (L - r) - c dL/dt`` is gain ``-s (g theta + d)`` times ``u`` plus bias
    ``-s k0 (g theta + d) - c g theta_dot``.
    """
    names = muscle_map.muscle_names
    for p, flexor, extensor in zip(muscle_map, names[0::2], names[1::2], strict=True):
        for gear, muscle in ((-1.0, flexor), (1.0, extensor)):
            s, d = p.stiffness_scale, p.rest_angle - gear * p.neutral
            spec.add_actuator(
                name=muscle,
                target=p.joint,
                trntype=mujoco.mjtTrn.mjTRN_JOINT,
                gear=[gear, 0, 0, 0, 0, 0],
                gaintype=mujoco.mjtGain.mjGAIN_AFFINE,
                biastype=mujoco.mjtBias.mjBIAS_AFFINE,
                gainprm=[-s * d, -s, 0, 0, 0, 0, 0, 0, 0, 0],
                biasprm=[-s * k0 * d, -s * k0, -p.damping, 0, 0, 0, 0, 0, 0, 0],
                ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE,
                forcelimited=mujoco.mjtLimited.mjLIMITED_FALSE,
            )
    for kind in ("subtreecom", "subtreelinvel"):
        spec.add_sensor(
            name=f"neurobody_{kind}",
            type=getattr(mujoco.mjtSensor, f"mjSENS_{kind.upper()}"),
            objtype=mujoco.mjtObj.mjOBJ_BODY,
            objname=root_body,
        )
    spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, 1920)
    spec.visual.global_.offheight = max(spec.visual.global_.offheight, 1080)


@dataclass(frozen=True, eq=False)
class MuscleIndex:
    """Where a body's muscles are in its model and state, one entry per muscle (``[N]``) unless
    named otherwise: what the backends and the C library (:class:`~bodies.mujoco.native.NativeMuscles`)
    read, instead of the body itself.

    The fields are never rebound; ``scale``, ``damping`` and ``strength`` are changed in place by
    the damage schedule (:class:`~bodies.mujoco.damage.DamageSchedule`), because the C library
    reads every array through its address.

    Attributes:
        act, qadr, dadr: the muscle's actuator id, its joint's ``qpos`` and ``qvel`` address (int64).
        gear: -1 (flexor) or +1 (extensor).
        rest: the rest length ``r``.
        offset: ``L = gear * theta + offset`` (``2r - gear * theta_n``).
        scale, damping: ``s`` and ``c`` of eq 15, times the muscle's strength.
        strength: the damage schedule's factor now (1: intact).
        ib_muscles, ib_gain, ib_qadr: the muscles whose Ib is a joint angle (``[M]``), the gain of
            that angle and the joint's ``qpos`` address.
        com_cols: the ``sensordata`` columns of the root's centre of mass and its velocity (``[6]``).
        k0: the reference stiffness of eq 16.
        ib_force: the Ib signal of the other muscles is the actuator force (else eq 4's tension).
    """

    act: np.ndarray
    qadr: np.ndarray
    dadr: np.ndarray
    gear: np.ndarray
    rest: np.ndarray
    offset: np.ndarray
    scale: np.ndarray
    damping: np.ndarray
    strength: np.ndarray
    ib_muscles: np.ndarray
    ib_gain: np.ndarray
    ib_qadr: np.ndarray
    com_cols: np.ndarray
    k0: float
    ib_force: bool

    @classmethod
    def of(cls, model: mujoco.MjModel, muscle_map: MuscleMap, k0: float, ib_force: bool) -> MuscleIndex:
        """The index of the resolved ``muscle_map`` in ``model`` (built by :func:`add_muscles`)."""
        pairs = muscle_map.pairs
        joints = [model.joint(p.joint) for p in pairs for _ in range(2)]
        gear = np.tile([-1.0, 1.0], len(pairs))
        rest = np.repeat([p.rest_angle for p in pairs], 2)
        ib_joint = [p.ib_joint for p in pairs for _ in range(2)]
        ib_muscles = np.array([i for i, j in enumerate(ib_joint) if j is not None], dtype=np.int64)
        ib_sign = np.repeat([p.ib_joint_sign for p in pairs], 2)
        com = int(model.sensor("neurobody_subtreecom").adr[0])
        vel = int(model.sensor("neurobody_subtreelinvel").adr[0])
        return cls(
            act=np.array([model.actuator(n).id for n in muscle_map.muscle_names], dtype=np.int64),
            qadr=np.array([int(j.qposadr[0]) for j in joints], dtype=np.int64),
            dadr=np.array([int(j.dofadr[0]) for j in joints], dtype=np.int64),
            gear=gear,
            rest=rest,
            # L = 2r + g (theta - theta_n) = g theta + offset
            offset=2.0 * rest - gear * np.repeat([p.neutral for p in pairs], 2),
            scale=np.repeat([p.stiffness_scale for p in pairs], 2),
            damping=np.repeat([p.damping for p in pairs], 2),
            strength=np.ones(len(gear)),
            ib_muscles=ib_muscles,
            ib_gain=(gear * ib_sign)[ib_muscles],
            ib_qadr=np.array([int(model.joint(j).qposadr[0]) for j in ib_joint if j is not None], dtype=np.int64),
            com_cols=np.r_[com : com + 3, vel : vel + 3].astype(np.int64),
            k0=float(k0),
            ib_force=bool(ib_force),
        )

    @property
    def n(self) -> int:
        return len(self.act)

    def state(self, qpos: np.ndarray, qvel: np.ndarray, ctrl: np.ndarray) -> tuple[np.ndarray, ...]:
        """Muscle lengths ``L``, lengthening velocities ``dL/dt`` and controls ``tanh(alpha)``,
        each ``[B, N]``, of the copies' ``qpos``, ``qvel`` and ``ctrl`` rows."""
        return self.gear * qpos[:, self.qadr] + self.offset, self.gear * qvel[:, self.dadr], ctrl[:, self.act]

    def force(self, length: np.ndarray, velocity: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The actuator force of every muscle, eq 15 as MuJoCo evaluates it."""
        return -self.scale * (self.k0 + u) * (length - self.rest) - self.damping * velocity

    def outputs(self, qpos: np.ndarray, qvel: np.ndarray, ctrl: np.ndarray, sensordata: np.ndarray) -> np.ndarray:
        """The body outputs of every copy, ``[B, 3N + 6]``: lengths, velocities, Ib (eq 4's
        ``S^Ib``, the actuator force, or a joint angle), then the centre of mass and its velocity
        (the C library's ``nb_mj_observe`` does the same operations in the same order)."""
        n = self.n
        out = np.empty((len(qpos), 3 * n + 6))
        length, velocity, u = self.state(qpos, qvel, ctrl)
        out[:, :n], out[:, n : 2 * n] = length, velocity
        if self.ib_force:
            out[:, 2 * n : 3 * n] = self.force(length, velocity, u)
        else:
            out[:, 2 * n : 3 * n] = (self.k0 + u) / self.k0 * (length - self.rest) / self.rest * self.strength
        if self.ib_muscles.size:
            out[:, 2 * n + self.ib_muscles] = self.ib_gain * qpos[:, self.ib_qadr]
        out[:, 3 * n :] = sensordata[:, self.com_cols]
        return out
