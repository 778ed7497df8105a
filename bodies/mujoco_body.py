"""A generic MuJoCo body driven by antagonistic muscle pairs (Shim & Husbands 2015, sections 4.5-4.6).

Any MJCF model becomes an :class:`~neurobody.body.ExternalBody` once a :class:`MuscleMap` names the
hinge or slide joints that carry an antagonistic pair of "torsional muscles" (section 4.5.1: the
angular version of the mass-spring muscle, eqs 15-16). Each muscle is a MuJoCo ``general``
actuator with affine gain and bias, so MuJoCo itself evaluates

    F = -s * (k0 + tanh(alpha)) * (L - r) - c * dL/dt        (eqs 15-16, k = k0 + tanh(alpha))

at every physics step (and every RK4 stage), with ``ctrl = tanh(alpha)``; ``s`` is a stiffness
scale that carries the paper's dimensionless stiffness to the body's units (N m / rad).

Muscle length (Figure 10's caption): on a joint of angle ``theta`` and neutral angle ``theta_n``
the pair's lengths are ``L = 2r - (theta - theta_n)`` (the *flexor*, which shortens as the angle
grows) and ``L = 2r + (theta - theta_n)`` (the *extensor*), so at the neutral angle both sit at
twice their rest angle ``r``, pre-stretched, and one lengthens while the other shortens. A
stiffer flexor turns the joint towards ``+r``, a stiffer extensor towards ``-r``: the pair moves
the joint within ``theta_n +/- r``.

A batch of ``B`` independent copies is stepped in C: by default (the ``"native"`` backend) by
:mod:`bodies.mujoco_native`, one ``MjData`` per copy observed and stepped by a small C library
that a fused simulator also calls inside its own loop, so that the physics and the neural steps
of many control steps run in one compiled call; or by :class:`mujoco.batch.Batch`, or by
``mj_step(..., nstep)`` from Python over one ``MjData`` per copy (bit-identical to the batch).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from dm_control import mjcf  # noqa: E402
from torch import Tensor  # noqa: E402

from neurobody.body import BODY_OUTPUTS, CompiledBody, ExternalBody  # noqa: E402
from neurobody.fused import compiler  # noqa: E402

from .mujoco_native import NativeMuscles  # noqa: E402

try:  # new in MuJoCo 4: many simulations stepped on a thread pool
    from mujoco.batch import Batch, SimulationError
except ImportError:  # pragma: no cover - older MuJoCo: the loop backend serves alone
    Batch = SimulationError = None

__all__ = [
    "DEFAULT_REST_ANGLE",
    "BodyUnstableError",
    "MJCFError",
    "MuscleDamage",
    "MuscleMapError",
    "MuscleSpec",
    "MuscleMap",
    "MujocoBody",
    "default_backend",
    "write_video",
]

#: Rest angle (rad, or m on a slide) of a muscle on a joint without a range.
DEFAULT_REST_ANGLE = 0.5

_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}
_MUSCLE_JOINTS = (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE)
_JOINT_TYPE_NAMES = {0: "free", 1: "ball", 2: "slide", 3: "hinge"}
# warnings after which MuJoCo has reset a simulation: it had diverged. A reset zeroes the counts
# before counting the warning, so they are cleared before each step and read after it.
_DIVERGENCE_WARNINGS = slice(int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQACC) + 1)
assert int(mujoco.mjtWarning.mjWARN_BADQVEL) in range(_DIVERGENCE_WARNINGS.start, _DIVERGENCE_WARNINGS.stop)
_IB_KINDS = ("tension", "force")
# everything a simulation's future depends on (time, qpos, qvel, act, warm start, ctrl, ...)
_STATE = mujoco.mjtState.mjSTATE_INTEGRATION
# the costly parts of a frame under software GL
_EFFECTS = (mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_SKYBOX)


class BodyUnstableError(RuntimeError):
    """The physics of some batch elements diverged (NaN state or a MuJoCo divergence warning).

    ``indices`` lists the elements; MuJoCo has already reset them to the model's initial state.
    """

    def __init__(self, indices: Sequence[int], message: str):
        self.indices = tuple(int(i) for i in indices)
        super().__init__(message)


class MJCFError(ValueError):
    """An MJCF model that fails to parse or compile; the message is MuJoCo's, with the source."""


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


@dataclass(frozen=True)
class MuscleDamage:
    """From simulated time ``time`` (s) on, the muscles ``muscles`` keep ``factor`` of their strength.

    A muscle's whole force (eq 15: its elastic, active and viscous parts, ``s`` and ``c`` alike)
    scales by ``factor``, and so does its tension signal ``S^Ib`` (eq 4; the Golgi tendon organ
    feels the weakened muscle's force): 0 disables the muscle, leaving its joint passive.
    ``muscles`` names muscles (``"<joint>_flexor"``, ``"<joint>_extensor"``) or joints (both
    muscles of the pair). The change takes effect at the first physics step at or after ``time``.
    """

    time: float
    muscles: tuple[str, ...]
    factor: float

    def __post_init__(self) -> None:
        muscles = (self.muscles,) if isinstance(self.muscles, str) else tuple(self.muscles)
        if not muscles:
            raise ValueError("a muscle damage names no muscle")
        if not (math.isfinite(self.time) and self.time >= 0):
            raise ValueError(f"damage time must be finite and >= 0 s, got {self.time}")
        if not (math.isfinite(self.factor) and self.factor >= 0):
            raise ValueError(f"damage factor must be finite and >= 0 (0 disables a muscle), got {self.factor}")
        object.__setattr__(self, "muscles", muscles)


def _load_spec(model: str | os.PathLike | mjcf.RootElement | mujoco.MjSpec, assets: dict | None):
    """Parse ``model`` into an ``MjSpec``; return it with a description of the source."""
    assets = dict(assets or {})
    if isinstance(model, mujoco.MjSpec):
        return model.copy(), "the given MjSpec"
    if isinstance(model, mjcf.RootElement):
        source = f"the dm_control.mjcf model {model.model!r}"
        xml, assets = model.to_xml_string(), {**model.get_assets(), **assets}
    elif isinstance(model, (str, os.PathLike)) and not str(model).lstrip().startswith("<"):
        path = Path(model)
        if not path.is_file():
            raise FileNotFoundError(f"no MJCF file at {path}")
        source = f"the MJCF file {path}"
        try:
            return mujoco.MjSpec.from_file(str(path), assets=assets), source
        except ValueError as err:
            raise MJCFError(f"MuJoCo could not parse {source}:\n{err}") from err
    elif isinstance(model, str):
        source, xml = "the MJCF XML string", model
    else:
        raise TypeError(f"model must be a path, an XML string, an MjSpec or an mjcf.RootElement, got {type(model)}")
    try:
        return mujoco.MjSpec.from_string(xml, assets=assets), source
    except ValueError as err:
        raise MJCFError(f"MuJoCo could not parse {source}:\n{err}\n--- source ---\n{_excerpt(xml)}") from err


def _excerpt(xml: str, lines: int = 40) -> str:
    text = xml.splitlines()
    return "\n".join(text[:lines] + ([f"... ({len(text) - lines} more lines)"] if len(text) > lines else []))


def _compile(spec: mujoco.MjSpec, source: str) -> mujoco.MjModel:
    try:
        return spec.compile()
    except ValueError as err:
        raise MJCFError(f"MuJoCo could not compile {source}:\n{err}") from err


def default_backend() -> str:
    """The backend of a :class:`MujocoBody` that names none: ``$NEUROBODY_MUJOCO_BACKEND`` if set,
    else ``"native"`` where a C++ compiler is found, else ``"batch"`` (or ``"loop"`` without
    :mod:`mujoco.batch`). Runs made before the native backend existed used ``"batch"``:
    ``NEUROBODY_MUJOCO_BACKEND=batch`` repeats them."""
    chosen = os.environ.get("NEUROBODY_MUJOCO_BACKEND")
    if chosen:
        return chosen
    if compiler() is not None:
        return "native"
    return "batch" if Batch is not None else "loop"


class _BatchBackend:
    """``B`` simulations in the state rows of a :class:`mujoco.batch.Batch`, stepped on its threads."""

    def __init__(self, model: mujoco.MjModel, nsim: int, nthread: int):
        self.batch = Batch(model, nsim=nsim, nthread=nthread)
        self.qpos, self.qvel, self.ctrl = (self.batch.bind(f) for f in ("qpos", "qvel", "ctrl"))
        self.sensordata = self.batch.bind("sensordata")
        self.site_xpos = self.batch.bind("site_xpos")
        self.warnings = self.batch.warning[:, :, 1]  # live, writable counts, [B, mjNWARNING]
        self._model = model

    def reset(self) -> None:
        self.batch.reset(stage=mujoco.mjtStage.mjSTAGE_VEL)

    def command(self, act: np.ndarray, u: np.ndarray) -> None:
        """``ctrl = tanh(u)`` on the actuators ``act`` (eq 16)."""
        self.ctrl[:, act] = np.tanh(u)

    def get_state(self) -> np.ndarray:
        return self.batch.state.copy()

    def set_state(self, state: np.ndarray) -> None:
        self.batch.state[:] = state
        self.batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)

    def step(self, nstep: int) -> None:
        """``nstep`` physics steps, then the position and velocity stages (sensors) at the new state."""
        self.warnings[:, _DIVERGENCE_WARNINGS] = 0
        try:
            self.batch.step(nstep=nstep, stage=mujoco.mjtStage.mjSTAGE_VEL)
        except SimulationError as err:
            raise BodyUnstableError(
                err.ids, f"MuJoCo raised an error in batch elements {list(err.ids)}: {err}"
            ) from err

    def data(self, index: int) -> mujoco.MjData:
        data = self.batch.get_data(index)
        mujoco.mj_forward(self._model, data)
        return data


class _LoopBackend:
    """One ``MjData`` per simulation, each advanced by ``mj_step(..., nstep)`` in C."""

    def __init__(self, model: mujoco.MjModel, nsim: int):
        self._model = model
        self._datas = [mujoco.MjData(model) for _ in range(nsim)]
        self.qpos = np.zeros((nsim, model.nq))
        self.qvel = np.zeros((nsim, model.nv))
        self.ctrl = np.zeros((nsim, model.nu))
        self.sensordata = np.zeros((nsim, model.nsensordata))
        self.site_xpos = np.zeros((nsim, model.nsite, 3))
        self.warnings = np.zeros((nsim, len(self._datas[0].warning)), dtype=np.int32)
        self._nstate = mujoco.mj_stateSize(model, _STATE)

    def reset(self) -> None:
        for d in self._datas:
            mujoco.mj_resetData(self._model, d)
            mujoco.mj_step1(self._model, d)
        self.ctrl[:] = 0.0
        self._pull()

    def command(self, act: np.ndarray, u: np.ndarray) -> None:
        """``ctrl = tanh(u)`` on the actuators ``act`` (eq 16)."""
        self.ctrl[:, act] = np.tanh(u)

    def step(self, nstep: int) -> None:
        for d, ctrl in zip(self._datas, self.ctrl, strict=True):
            d.ctrl[:] = ctrl
            for w in range(_DIVERGENCE_WARNINGS.start, _DIVERGENCE_WARNINGS.stop):
                d.warning[w].number = 0
            mujoco.mj_step(self._model, d, nstep)
            mujoco.mj_step1(self._model, d)  # sensors at the new state, as Batch's mjSTAGE_VEL
        self._pull()

    def get_state(self) -> np.ndarray:
        state = np.empty((len(self._datas), self._nstate))
        for d, row in zip(self._datas, state, strict=True):
            mujoco.mj_getState(self._model, d, row, _STATE)
        return state

    def set_state(self, state: np.ndarray) -> None:
        for d, row in zip(self._datas, state, strict=True):
            mujoco.mj_setState(self._model, d, row, _STATE)
            mujoco.mj_step1(self._model, d)
        self.ctrl[:] = [d.ctrl for d in self._datas]
        self._pull()

    def _pull(self) -> None:
        for i, d in enumerate(self._datas):
            self.qpos[i], self.qvel[i], self.sensordata[i] = d.qpos, d.qvel, d.sensordata
            self.ctrl[i] = d.ctrl
            self.site_xpos[i] = d.site_xpos
            for w in range(_DIVERGENCE_WARNINGS.start, _DIVERGENCE_WARNINGS.stop):
                self.warnings[i, w] = d.warning[w].number

    def data(self, index: int) -> mujoco.MjData:
        data = mujoco.MjData(self._model)
        mujoco.mj_copyData(data, self._model, self._datas[index])
        mujoco.mj_forward(self._model, data)
        return data


class _NativeBackend(_LoopBackend):
    """One ``MjData`` per simulation, observed, commanded and stepped in C on ``nthread`` threads
    (:mod:`bodies.mujoco_native`); the fused co-simulation calls the same C per system."""

    def __init__(self, model: mujoco.MjModel, nsim: int, nthread: int, body: MujocoBody):
        super().__init__(model, nsim)
        self.nthread = nthread
        arrays = {
            "act": body._act,
            "qadr": body._qadr,
            "dadr": body._dadr,
            "ib_muscles": body._ib_muscles,
            "ib_qadr": body._ib_qadr,
            "com_cols": body._com_cols,
            "gear": body._gear,
            "offset": body._offset,
            "rest": body._rest,
            "strength": body._strength,
            "scale": body._scale,
            "damping": body._damping,
            "ib_gain": body._ib_gain,
        }
        self.native = NativeMuscles(model, self._datas, arrays, body.k0, body.ib_kind == "force")

    def command(self, act: np.ndarray, u: np.ndarray) -> None:
        self.native.command(u)
        self.ctrl[:, act] = [d.ctrl[act] for d in self._datas]

    def step(self, nstep: int) -> None:
        self.native.step(nstep, self.nthread)
        self._pull()


class MujocoBody(ExternalBody):
    """An MJCF model with antagonistic muscle pairs on some joints, as an external body.

    Args:
        model: a path to an MJCF file, an MJCF XML string, an ``mjcf.RootElement`` or an ``MjSpec``.
        muscles: a :class:`MuscleMap`, or a sequence of :class:`MuscleSpec` or joint names.
        batch_size: ``B``, the number of independent copies stepped together.
        assets: files the MJCF refers to (``{name: bytes}``), beside those an ``mjcf`` model has.
        timestep: the physics step (s); ``None`` keeps the model's.
        integrator: ``"RK4"`` (default), ``"Euler"``, ``"implicit"`` or ``"implicitfast"``. RK4,
            as the paper (section 4.1); the first-order ones let the internal muscle forces alone
            drift a free-floating body (an integrator artefact measured on the swimmer).
        k0: the reference stiffness ``k0`` of eq 16.
        stiffness_scale, damping: defaults for the pairs' :class:`MuscleSpec` fields.
        ib: the Ib signal of pairs without an ``ib_joint``: ``"tension"`` (default), eq 4's
            normalised tension ``S^Ib = (k / k0) (L - r) / r``, positive when stretched; or
            ``"force"``, the actuator force as MuJoCo reports it (N m, negative when pulling).
        root_body: the body whose subtree's centre of mass is ``com_pos``/``com_vel``; ``None``
            takes the top-level body that holds the muscle joints.
        nthread: threads of the batch (``None``: one per core, at most ``B``).
        backend: ``"native"`` (one ``MjData`` per copy, observed and stepped in C,
            :mod:`bodies.mujoco_native`; needs a C++ compiler), ``"batch"``
            (:class:`mujoco.batch.Batch`) or ``"loop"`` (one ``MjData`` per copy, stepped from
            Python); ``None``: :func:`default_backend`.
            Only ``"native"`` gives :meth:`compiled`, with which a fused simulator runs the
            physics inside its own loop (``Simulator(compile="fused")``). The backends agree
            to rounding (``ctrl = tanh(command)`` is NumPy's tanh in the first two, C's in the
            last), so a chaotic run's details depend on the backend.

    Actuators the model already has keep ``ctrl = 0``. ``model`` (the compiled ``MjModel``),
    ``physics_dt``, ``muscle_names`` and ``muscle_map`` (with every default filled in) describe
    the result.
    """

    com_dim = 3

    def __init__(
        self,
        model: str | os.PathLike | mjcf.RootElement | mujoco.MjSpec,
        muscles: MuscleMap | Sequence[MuscleSpec | str],
        *,
        batch_size: int = 1,
        assets: dict[str, bytes] | None = None,
        timestep: float | None = None,
        integrator: str = "RK4",
        k0: float = 1.0,
        stiffness_scale: float = 1.0,
        damping: float = 2.0,
        ib: str = "tension",
        root_body: str | None = None,
        nthread: int | None = None,
        backend: str | None = None,
    ):
        if int(batch_size) < 1:
            raise ValueError(f"batch_size must be at least 1, got {batch_size}")
        if ib not in _IB_KINDS:
            raise ValueError(f"ib must be 'tension' or 'force', got {ib!r}")
        if integrator.lower() not in _INTEGRATORS:
            raise ValueError(f"unknown integrator {integrator!r}; choose from {sorted(_INTEGRATORS)}")
        backend = backend or default_backend()
        if backend not in ("batch", "loop", "native") or (backend == "batch" and Batch is None):
            raise ValueError(f"backend must be 'loop', 'native' or (with mujoco.batch) 'batch', got {backend!r}")
        self.muscle_map = muscles if isinstance(muscles, MuscleMap) else MuscleMap(tuple(muscles))
        if not len(self.muscle_map):
            raise MuscleMapError("the muscle map names no joint")
        self.batch_size = int(batch_size)
        self.n_muscles = self.muscle_map.n_muscles
        self.k0 = float(k0)
        self.ib_kind = ib
        self.integrator = integrator

        spec, self.source = _load_spec(model, assets)
        if timestep is not None:
            spec.option.timestep = float(timestep)
        spec.option.integrator = _INTEGRATORS[integrator.lower()]
        base = _compile(spec, self.source)
        pairs = self._resolve(base, stiffness_scale, damping)
        self.muscle_map = MuscleMap(pairs)
        self.root_body = root_body or self._default_root(base)
        if mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, self.root_body) < 0:
            raise MuscleMapError(f"root_body {self.root_body!r} is not a body of {self.source}")
        self._add_muscles(spec, pairs)
        self.model = _compile(spec, self.source)
        self.physics_dt = float(self.model.opt.timestep)
        self._index(pairs)
        self._init_damage()

        nthread = min(os.cpu_count() or 1, self.batch_size) if nthread is None else int(nthread)
        self._compiled: tuple[int, CompiledBody] | None = None
        if backend == "batch":
            self._sim = _BatchBackend(self.model, self.batch_size, nthread)
        elif backend == "native":
            self._sim = _NativeBackend(self.model, self.batch_size, nthread, self)
        else:
            self._sim = _LoopBackend(self.model, self.batch_size)
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self.reset()

    # ------------------------------------------------------------------ building
    def _resolve(self, base: mujoco.MjModel, stiffness_scale: float, damping: float) -> tuple[MuscleSpec, ...]:
        """Check the map against the model and fill in every default of its specs."""
        names = [base.joint(j).name for j in range(base.njnt)]
        types = {n: int(base.jnt_type[j]) for j, n in enumerate(names)}

        def check(joint: str, role: str) -> int:
            if joint not in types:
                listing = ", ".join(f"{n} ({_JOINT_TYPE_NAMES[t]})" for n, t in types.items()) or "none"
                raise MuscleMapError(f"{role} {joint!r} is not a joint of {self.source}; its joints: {listing}")
            if types[joint] not in (int(t) for t in _MUSCLE_JOINTS):
                raise MuscleMapError(
                    f"{role} {joint!r} is a {_JOINT_TYPE_NAMES[types[joint]]} joint; "
                    "a muscle pair needs a hinge or a slide joint"
                )
            return base.joint(joint).id

        pairs = []
        for p in self.muscle_map:
            j = check(p.joint, "muscle joint")
            if p.ib_joint is not None:
                check(p.ib_joint, "ib_joint")
            lo, hi = base.jnt_range[j]
            limited = bool(base.jnt_limited[j]) and hi > lo
            rest = p.rest_angle if p.rest_angle is not None else (0.5 * (hi - lo) if limited else DEFAULT_REST_ANGLE)
            neutral = (
                p.neutral
                if p.neutral is not None
                else (0.5 * (lo + hi) if limited else base.qpos0[base.jnt_qposadr[j]])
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

    def _default_root(self, base: mujoco.MjModel) -> str:
        roots = {int(base.body_rootid[base.jnt_bodyid[base.joint(p.joint).id]]) for p in self.muscle_map}
        if len(roots) != 1:
            names = sorted(base.body(r).name for r in roots)
            raise MuscleMapError(f"the muscle joints lie under several top-level bodies {names}; pass root_body")
        return base.body(roots.pop()).name

    def _add_muscles(self, spec: mujoco.MjSpec, pairs: Sequence[MuscleSpec]) -> None:
        """Two affine actuators per pair (eqs 15-16) and the centre-of-mass sensors of the root body.

        For gear ``g = -1`` (flexor) or ``+1`` (extensor) MuJoCo's actuator length is ``g theta``,
        the muscle's ``L = 2r + g (theta - theta_n) = g theta + r + d`` with ``d = r - g theta_n``,
        so ``-s (k0 + u) (L - r) - c dL/dt`` is gain ``-s (g theta + d)`` times ``u`` plus bias
        ``-s k0 (g theta + d) - c g theta_dot``.
        """
        names = self.muscle_map.muscle_names
        for p, flexor, extensor in zip(pairs, names[0::2], names[1::2], strict=True):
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
                    biasprm=[-s * self.k0 * d, -s * self.k0, -p.damping, 0, 0, 0, 0, 0, 0, 0],
                    ctrllimited=mujoco.mjtLimited.mjLIMITED_FALSE,
                    forcelimited=mujoco.mjtLimited.mjLIMITED_FALSE,
                )
        for kind in ("subtreecom", "subtreelinvel"):
            spec.add_sensor(
                name=f"neurobody_{kind}",
                type=getattr(mujoco.mjtSensor, f"mjSENS_{kind.upper()}"),
                objtype=mujoco.mjtObj.mjOBJ_BODY,
                objname=self.root_body,
            )
        spec.visual.global_.offwidth = max(spec.visual.global_.offwidth, 1920)
        spec.visual.global_.offheight = max(spec.visual.global_.offheight, 1080)

    def _index(self, pairs: Sequence[MuscleSpec]) -> None:
        """Index arrays, one entry per muscle, for vectorised reads of the state."""
        m = self.model
        names = self.muscle_map.muscle_names
        self._act = np.array([m.actuator(n).id for n in names])
        joints = [m.joint(p.joint) for p in pairs for _ in range(2)]
        self._qadr = np.array([int(j.qposadr[0]) for j in joints])
        self._dadr = np.array([int(j.dofadr[0]) for j in joints])
        self._gear = np.tile([-1.0, 1.0], len(pairs))
        self._rest = np.repeat([p.rest_angle for p in pairs], 2)
        # L = 2r + g (theta - theta_n) = g theta + offset
        self._offset = 2.0 * self._rest - self._gear * np.repeat([p.neutral for p in pairs], 2)
        self._scale = np.repeat([p.stiffness_scale for p in pairs], 2)
        self._damping = np.repeat([p.damping for p in pairs], 2)
        ib_joint = [p.ib_joint for p in pairs for _ in range(2)]
        self._ib_muscles = np.array([i for i, j in enumerate(ib_joint) if j is not None], dtype=int)
        ib_sign = np.repeat([p.ib_joint_sign for p in pairs], 2)
        self._ib_gain = (self._gear * ib_sign)[self._ib_muscles]
        self._ib_qadr = np.array([int(m.joint(j).qposadr[0]) for j in ib_joint if j is not None], dtype=int)
        com = int(m.sensor("neurobody_subtreecom").adr[0])
        vel = int(m.sensor("neurobody_subtreelinvel").adr[0])
        self._com_cols = np.r_[com : com + 3, vel : vel + 3]

    # ------------------------------------------------------------------ ExternalBody
    @property
    def muscle_names(self) -> tuple[str, ...]:
        return self.muscle_map.muscle_names

    @property
    def time(self) -> float:
        """Simulated time since :meth:`reset` (s)."""
        return self._steps * self.physics_dt

    def reset(self) -> None:
        """Every copy back to the model's initial state (``qpos0``, zero velocity), ``ctrl = 0``."""
        self._sim.reset()
        self._sim.ctrl[:] = 0.0
        self._steps = 0
        self._sync_damage()

    def advance(self, command: Tensor, duration: float) -> None:
        """Hold ``ctrl = tanh(command)`` (eq 16) for ``duration`` s of physics steps, run in C.

        Raises:
            ValueError: ``command`` not ``[B, n_muscles]`` or not finite, or ``duration`` not a
                positive whole number of physics steps.
            BodyUnstableError: some copies diverged (MuJoCo has reset them).
        """
        nstep = self._physics_steps(duration)
        u = torch.as_tensor(command).detach().to("cpu", torch.float64).numpy()
        if u.shape != (self.batch_size, self.n_muscles):
            raise ValueError(f"command has shape {tuple(u.shape)}, expected ({self.batch_size}, {self.n_muscles})")
        if not np.isfinite(u).all():
            bad = np.flatnonzero(~np.isfinite(u).all(axis=1)).tolist()
            raise ValueError(f"command is not finite in batch elements {bad}")
        self._sim.command(self._act, u)
        self._step_through_damage(nstep)

    def _physics_steps(self, duration: float) -> int:
        nstep = round(duration / self.physics_dt)
        if nstep < 1 or not math.isclose(nstep * self.physics_dt, duration, rel_tol=1e-9, abs_tol=1e-12):
            raise ValueError(
                f"duration {duration} s is not a positive whole number of physics steps of {self.physics_dt} s"
            )
        return nstep

    def compiled(self, duration: float) -> tuple[CompiledBody, int | None] | None:
        """With the ``"native"`` backend, the C entry points of control steps of ``duration``
        seconds (:class:`~neurobody.body.CompiledBody`), and how many control steps may pass
        before the damage schedule's next change (``None``: no change ahead); else ``None``."""
        if not isinstance(self._sim, _NativeBackend):
            return None
        nstep = self._physics_steps(duration)
        if self._compiled is None or self._compiled[0] != nstep:
            observe, act = self._sim.native.act_address(nstep)
            body = CompiledBody(
                observe,
                act,
                self._sim.native.address,
                self._sim.native.width,
                finish=self._finish_compiled,
                threads=self._sim.nthread,
                keep=(self._sim.native,),
            )
            self._compiled = (nstep, body)
        upcoming = [s for s in self._damage_steps if s > self._steps]
        return self._compiled[1], (None if not upcoming else (min(upcoming) - self._steps) // nstep)

    def _finish_compiled(self, control_steps: int, failed: Tensor) -> None:
        """After a fused call took ``control_steps`` control steps: the copies' arrays, the clock
        and the damage schedule brought up to date; the body's error where a copy failed."""
        self._steps += control_steps * self._compiled[0]
        self._sim._pull()
        bad = np.flatnonzero(failed.numpy())
        if bad.size:
            self._check_stable()
            raise ValueError(f"command is not finite in batch elements {bad.tolist()}")
        self._sync_damage()

    def _check_stable(self) -> None:
        warned = self._sim.warnings[:, _DIVERGENCE_WARNINGS].any(axis=1)
        if not warned.any() and np.isfinite(self._sim.qpos).all() and np.isfinite(self._sim.qvel).all():
            return
        finite = np.isfinite(self._sim.qpos).all(axis=1) & np.isfinite(self._sim.qvel).all(axis=1)
        bad = np.flatnonzero(warned | ~finite)
        if bad.size:
            raise BodyUnstableError(
                bad,
                f"the simulation diverged (NaN or huge qpos/qvel/qacc) in batch elements {bad.tolist()} "
                f"by t = {self.time:.4f} s; MuJoCo reset them. Reduce the timestep ({self.physics_dt} s, "
                f"integrator {self.integrator}) or the muscle stiffness or damping.",
            )

    def muscle_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Muscle lengths ``L``, lengthening velocities ``dL/dt`` and controls ``tanh(alpha)``, each ``[B, N]``."""
        length = self._gear * self._sim.qpos[:, self._qadr] + self._offset
        velocity = self._gear * self._sim.qvel[:, self._dadr]
        return length, velocity, self._sim.ctrl[:, self._act]

    def muscle_force(self) -> np.ndarray:
        """The actuator force of every muscle, eq 15 as MuJoCo evaluates it, ``[B, N]``."""
        return self._force(*self.muscle_state())

    def _force(self, length: np.ndarray, velocity: np.ndarray, u: np.ndarray) -> np.ndarray:
        return -self._scale * (self.k0 + u) * (length - self._rest) - self._damping * velocity

    def observe(self) -> dict[str, Tensor]:
        """Muscle ``length``, ``velocity``, ``ib`` ``[B, N]``; the root subtree's ``com_pos``, ``com_vel`` ``[B, 3]``.

        ``ib`` is eq 4's ``S^Ib`` (or the actuator force), or for pairs with an ``ib_joint`` that
        joint's angle times the muscle's gear and the pair's ``ib_joint_sign``. The tensors are
        float64 views of one fresh array.
        """
        n = self.n_muscles
        if isinstance(self._sim, _NativeBackend):
            flat = torch.from_numpy(self._sim.native.observe())
            return dict(zip(BODY_OUTPUTS, torch.split(flat, (n, n, n, 3, 3), dim=1), strict=True))
        out = np.empty((self.batch_size, 3 * n + 6))
        length, velocity, u = self.muscle_state()
        out[:, :n], out[:, n : 2 * n] = length, velocity
        if self.ib_kind == "tension":
            out[:, 2 * n : 3 * n] = (self.k0 + u) / self.k0 * (length - self._rest) / self._rest * self._strength
        else:
            out[:, 2 * n : 3 * n] = self._force(length, velocity, u)
        if self._ib_muscles.size:
            out[:, 2 * n + self._ib_muscles] = self._ib_gain * self._sim.qpos[:, self._ib_qadr]
        out[:, 3 * n :] = self._sim.sensordata[:, self._com_cols]
        flat = torch.from_numpy(out)
        return dict(zip(BODY_OUTPUTS, torch.split(flat, (n, n, n, 3, 3), dim=1), strict=True))

    def joint_positions(self, joints: Sequence[str]) -> np.ndarray:
        """The positions (angles) of the named single-DOF joints, ``[B, len(joints)]``."""
        adr = [int(self.model.joint(j).qposadr[0]) for j in joints]
        return self._sim.qpos[:, adr].copy()

    def site_positions(self, sites: Sequence[str]) -> np.ndarray:
        """The world positions of the named sites (fin tips, feet), ``[B, len(sites), 3]``."""
        ids = [int(self.model.site(s).id) for s in sites]
        return self._sim.site_xpos[:, ids].copy()

    def get_state(self) -> np.ndarray:
        """Every copy's full physics state (MuJoCo's ``mjSTATE_INTEGRATION``: time, ``qpos``, ``qvel``,
        controls, the solver's warm start, ...), ``[B, S]``: what :meth:`set_state` needs to continue
        a simulation exactly (to replay a stretch of a long run from a checkpoint)."""
        return self._sim.get_state()

    def set_state(self, state: np.ndarray) -> None:
        """Restore states taken by :meth:`get_state` (``[B, S]``); the outputs follow at once."""
        state = np.asarray(state, dtype=np.float64)
        expected = (self.batch_size, mujoco.mj_stateSize(self.model, _STATE))
        if state.shape != expected:
            raise ValueError(f"state has shape {state.shape}, expected {expected}")
        if not np.allclose(state[:, 0], state[0, 0]):
            raise ValueError("the copies of a batch share one clock; got states of different times")
        self._sim.set_state(state)
        self._steps = round(float(state[0, 0]) / self.physics_dt)
        self._sync_damage()

    # ------------------------------------------------------------------ damage (MuscleDamage)
    # Every copy of the batch shares one clock, so a schedule changes all of them at once. The
    # actuators' gains follow the body's own time (advance, reset, set_state), so any Simulator
    # path and any replay from a checkpoint see the schedule as the uninterrupted run did.
    @property
    def damage(self) -> tuple[MuscleDamage, ...]:
        """The damage schedule, in time order (empty: an intact body)."""
        return self._damage

    def set_damage(self, schedule: Iterable[MuscleDamage]) -> MujocoBody:
        """Replace the damage schedule (see :class:`MuscleDamage`; factors of events on the same
        muscle multiply) and apply it at the current time; returns the body.

        Raises:
            MuscleMapError: an event names neither a muscle nor a muscle joint of this body.
        """
        events = list(schedule)
        for event in events:
            if not isinstance(event, MuscleDamage):
                raise TypeError(f"a damage schedule holds MuscleDamage events, got {type(event).__name__}")
        events.sort(key=lambda d: d.time)
        names = self.muscle_names
        joints = [p.joint for p in self.muscle_map]
        masks = []
        for event in events:
            mask = np.zeros(self.n_muscles, dtype=bool)
            for name in event.muscles:
                if name in names:
                    mask[names.index(name)] = True
                elif name in joints:
                    mask[2 * joints.index(name) : 2 * joints.index(name) + 2] = True
                else:
                    raise MuscleMapError(f"damage names {name!r}, neither a muscle {list(names)} nor a joint {joints}")
            masks.append(mask)
        self._damage = tuple(events)
        self._damage_steps = [math.ceil(d.time / self.physics_dt - 1e-9) for d in events]
        self._damage_masks = masks
        self._sync_damage()
        return self

    def strength(self) -> np.ndarray:
        """Each muscle's strength factor now, ``[N]`` (1: intact)."""
        return self._strength.copy()

    def _init_damage(self) -> None:
        self._intact = (
            self.model.actuator_gainprm[self._act].copy(),
            self.model.actuator_biasprm[self._act].copy(),
            self._scale.copy(),
            self._damping.copy(),
        )
        self._damage, self._damage_steps, self._damage_masks = (), [], []
        self._strength, self._intact_now = np.ones(self.n_muscles), True

    def _sync_damage(self) -> None:
        """Put the gains of the schedule at the current time into the model (and the batch's copy)."""
        if not self._damage and self._intact_now:
            return  # the hot path of an intact body
        strength = np.ones(self.n_muscles)
        for step, mask, event in zip(self._damage_steps, self._damage_masks, self._damage, strict=True):
            if step <= self._steps:
                strength[mask] *= event.factor
        if np.array_equal(strength, self._strength):
            return
        gain, bias, scale, damping = self._intact
        self.model.actuator_gainprm[self._act] = gain * strength[:, None]
        self.model.actuator_biasprm[self._act] = bias * strength[:, None]
        if isinstance(self._sim, _BatchBackend):  # the batch steps its own copy of the model
            self._sim.batch.expand("actuator_gainprm")[:, self._act] = self.model.actuator_gainprm[self._act]
            self._sim.batch.expand("actuator_biasprm")[:, self._act] = self.model.actuator_biasprm[self._act]
        # in place: the native backend reads these arrays through their addresses
        np.multiply(scale, strength, out=self._scale)
        np.multiply(damping, strength, out=self._damping)
        self._strength[:] = strength
        self._intact_now = bool((strength == 1).all())

    def _step_through_damage(self, nstep: int) -> None:
        """``nstep`` physics steps, split at the schedule's events so that each takes effect at its step."""
        while nstep:
            upcoming = [s for s in self._damage_steps if self._steps < s < self._steps + nstep]
            part = min(upcoming, default=self._steps + nstep) - self._steps
            self._sim.step(part)
            self._steps += part
            self._check_stable()
            self._sync_damage()
            nstep -= part

    # ------------------------------------------------------------------ rendering
    def render(
        self,
        index: int = 0,
        width: int = 640,
        height: int = 480,
        camera: str | int | None = None,
        trails: Sequence[np.ndarray] = (),
        trail_colours: Sequence[Sequence[float]] | None = None,
        trail_width: float = 2.0,
        effects: bool = True,
    ) -> np.ndarray:
        """An RGB frame ``[height, width, 3]`` (uint8) of batch element ``index`` (``MUJOCO_GL=egl`` by default).

        ``camera`` is a camera name or id of the model, or ``None`` for MuJoCo's free camera.
        ``trails`` are polylines ``[T, 3]`` in world coordinates (e.g. past fin-tip or foot
        positions from :meth:`site_positions`, Figures 13 and 16) drawn into the scene as lines
        ``trail_width`` pixels wide, each in its colour of ``trail_colours`` (RGBA).
        ``effects=False`` turns reflections, shadows and the skybox off: with software GL (Mesa)
        a frame then renders about ten times faster.
        """
        key = (int(width), int(height))
        if key not in self._renderers:
            try:
                self._renderers[key] = mujoco.Renderer(self.model, height=key[1], width=key[0])
            except Exception as err:
                raise RuntimeError(
                    f"could not create a MuJoCo renderer (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}); headless "
                    "rendering needs MUJOCO_GL=egl (or osmesa) set before mujoco is first imported"
                ) from err
        renderer = self._renderers[key]
        renderer.update_scene(self._sim.data(index), camera=-1 if camera is None else camera)
        for flag in _EFFECTS:
            renderer.scene.flags[flag] = effects
        colours = trail_colours or [(1.0, 0.2, 0.2, 1.0)] * len(trails)
        for points, rgba in zip(trails, colours, strict=True):
            _add_polyline(renderer.scene, np.asarray(points, dtype=np.float64), rgba, trail_width)
        return renderer.render()

    def close(self) -> None:
        """Release the renderers' GL contexts."""
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()

    def __enter__(self) -> MujocoBody:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _add_polyline(scene: mujoco.MjvScene, points: np.ndarray, rgba: Sequence[float], width: float) -> None:
    """Append the segments of ``points [T, 3]`` to ``scene`` as lines ``width`` pixels wide (as
    many as it has room for)."""
    rgba = np.asarray(rgba, dtype=np.float32)
    for a, b in zip(points[:-1], points[1:], strict=True):
        if scene.ngeom >= scene.maxgeom:
            return
        if not np.linalg.norm(b - a) > 0:
            continue
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.zeros(9), rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width, a, b)
        scene.ngeom += 1


def add_checker_floor(
    root: mjcf.RootElement,
    rgb1: Sequence[float],
    rgb2: Sequence[float],
    repeat: float,
    size: float,
    light_height: float,
    **floor: object,
) -> None:
    """A checkered floor plane of half-size ``size`` and a light overhead (for the eye, and for
    contacts where ``floor`` sets them); ``floor`` goes to the floor geom (e.g. ``pos``, ``contype``)."""
    root.asset.add("texture", name="grid", type="2d", builtin="checker", rgb1=rgb1, rgb2=rgb2, width=300, height=300)
    root.asset.add("material", name="grid", texture="grid", texrepeat=(repeat, repeat), reflectance=0.1)
    root.worldbody.add("light", pos=(0, 0, light_height), dir=(0, 0, -1), directional=True)
    root.worldbody.add("geom", name="floor", type="plane", size=(size, size, 0.1), material="grid", **floor)


def write_video(path: str | os.PathLike, frames: Iterable[np.ndarray], fps: float = 30.0) -> Path:
    """Write RGB frames (as :meth:`MujocoBody.render` gives) to an MP4 (or GIF) file with imageio."""
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with imageio.get_writer(path, fps=fps) as writer:
        for frame in frames:
            writer.append_data(np.asarray(frame))
    return path
