"""The three ways a :class:`~bodies.mujoco.MujocoBody` steps its ``B`` copies in C.

* ``"native"`` (:class:`NativeBackend`): one ``MjData`` per copy, observed, commanded and stepped
  by the small C library of :mod:`bodies.mujoco.native`, which a fused simulator also calls inside
  its own loop (:meth:`NativeBackend.compiled`);
* ``"batch"`` (:class:`BatchBackend`): the state rows of a :class:`mujoco.batch.Batch`, stepped on
  its threads;
* ``"loop"`` (:class:`LoopBackend`): one ``MjData`` per copy, each advanced by
  ``mj_step(..., nstep)`` from Python (bit-identical to the batch).

Each is given the model and the body's :class:`~bodies.mujoco.muscles.MuscleIndex`, and keeps
live ``[B, ...]`` arrays ``qpos``, ``qvel``, ``ctrl``, ``sensordata``, ``site_xpos`` and
``warnings`` (MuJoCo's warning counts) that describe the copies after every call.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

import mujoco
import numpy as np
from torch import Tensor

from neurobody.body import CompiledBody
from neurobody.fused import compiler

from .muscles import MuscleIndex
from .native import NativeMuscles

try:  # new in MuJoCo 4: many simulations stepped on a thread pool
    from mujoco.batch import Batch, SimulationError
except ImportError:  # pragma: no cover - older MuJoCo: the loop backend serves alone
    Batch = SimulationError = None

__all__ = [
    "BACKENDS",
    "DIVERGENCE_WARNINGS",
    "STATE",
    "Backend",
    "BatchBackend",
    "BodyUnstableError",
    "LoopBackend",
    "NativeBackend",
    "default_backend",
    "make_backend",
]

#: The names a body's ``backend`` may take here (``"batch"`` only with :mod:`mujoco.batch`).
BACKENDS = ("native", "batch", "loop") if Batch is not None else ("native", "loop")
#: Warnings after which MuJoCo has reset a simulation: it had diverged. A reset zeroes the counts
#: before counting the warning, so they are cleared before each step and read after it.
DIVERGENCE_WARNINGS = slice(int(mujoco.mjtWarning.mjWARN_BADQPOS), int(mujoco.mjtWarning.mjWARN_BADQACC) + 1)
assert int(mujoco.mjtWarning.mjWARN_BADQVEL) in range(DIVERGENCE_WARNINGS.start, DIVERGENCE_WARNINGS.stop)
#: Everything a simulation's future depends on (time, qpos, qvel, act, warm start, ctrl, ...).
STATE = mujoco.mjtState.mjSTATE_INTEGRATION


class BodyUnstableError(RuntimeError):
    """The physics of some batch elements diverged (NaN state or a MuJoCo divergence warning).

    ``indices`` lists the elements; MuJoCo has already reset them to the model's initial state.
    """

    def __init__(self, indices: Sequence[int], message: str):
        self.indices = tuple(int(i) for i in indices)
        super().__init__(message)


def default_backend() -> str:
    """The backend of a :class:`~bodies.mujoco.MujocoBody` that names none:
    ``$NEUROBODY_MUJOCO_BACKEND`` if set, else ``"native"`` where a C++ compiler is found, else
    ``"batch"`` (or ``"loop"`` without :mod:`mujoco.batch`). Runs made before the native backend
    existed used ``"batch"``: ``NEUROBODY_MUJOCO_BACKEND=batch`` repeats them."""
    chosen = os.environ.get("NEUROBODY_MUJOCO_BACKEND")
    if chosen:
        return chosen
    if compiler() is not None:
        return "native"
    return "batch" if Batch is not None else "loop"


class Backend:
    """What the backends share: the index, the live arrays, commands and the outputs computed
    from the arrays (:meth:`~bodies.mujoco.muscles.MuscleIndex.outputs`)."""

    index: MuscleIndex
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    sensordata: np.ndarray
    site_xpos: np.ndarray
    warnings: np.ndarray

    def command(self, u: np.ndarray) -> None:
        """``ctrl = tanh(u)`` on the muscle actuators (eq 16)."""
        self.ctrl[:, self.index.act] = np.tanh(u)

    def observe(self) -> np.ndarray:
        """The body outputs of every copy, ``[B, 3N + 6]``."""
        return self.index.outputs(self.qpos, self.qvel, self.ctrl, self.sensordata)

    def unstable(self) -> np.ndarray:
        """The copies that diverged in the last step: a divergence warning, or a state not finite."""
        warned = self.warnings[:, DIVERGENCE_WARNINGS].any(axis=1)
        if not warned.any() and np.isfinite(self.qpos).all() and np.isfinite(self.qvel).all():
            return np.zeros(0, dtype=np.int64)
        finite = np.isfinite(self.qpos).all(axis=1) & np.isfinite(self.qvel).all(axis=1)
        return np.flatnonzero(warned | ~finite)

    def actuators_changed(self) -> None:
        """The model's muscle gains changed (the damage schedule): nothing to do where the copies
        step the body's own model."""


class BatchBackend(Backend):
    """``B`` simulations in the state rows of a :class:`mujoco.batch.Batch`, stepped on its threads."""

    def __init__(self, model: mujoco.MjModel, index: MuscleIndex, nsim: int, nthread: int):
        self.index = index
        self.batch = Batch(model, nsim=nsim, nthread=nthread)
        self.qpos, self.qvel, self.ctrl = (self.batch.bind(f) for f in ("qpos", "qvel", "ctrl"))
        self.sensordata = self.batch.bind("sensordata")
        self.site_xpos = self.batch.bind("site_xpos")
        self.warnings = self.batch.warning[:, :, 1]  # live, writable counts, [B, mjNWARNING]
        self._model = model

    def reset(self) -> None:
        self.batch.reset(stage=mujoco.mjtStage.mjSTAGE_VEL)

    def get_state(self) -> np.ndarray:
        return self.batch.state.copy()

    def set_state(self, state: np.ndarray) -> None:
        self.batch.state[:] = state
        self.batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL)

    def step(self, nstep: int) -> None:
        """``nstep`` physics steps, then the position and velocity stages (sensors) at the new state."""
        self.warnings[:, DIVERGENCE_WARNINGS] = 0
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

    def actuators_changed(self) -> None:
        """The batch steps its own copy of the model: the muscles' gains copied into it."""
        act = self.index.act
        self.batch.expand("actuator_gainprm")[:, act] = self._model.actuator_gainprm[act]
        self.batch.expand("actuator_biasprm")[:, act] = self._model.actuator_biasprm[act]


class LoopBackend(Backend):
    """One ``MjData`` per simulation, each advanced by ``mj_step(..., nstep)`` in C."""

    def __init__(self, model: mujoco.MjModel, index: MuscleIndex, nsim: int):
        self.index = index
        self._model = model
        self._datas = [mujoco.MjData(model) for _ in range(nsim)]
        self.qpos = np.zeros((nsim, model.nq))
        self.qvel = np.zeros((nsim, model.nv))
        self.ctrl = np.zeros((nsim, model.nu))
        self.sensordata = np.zeros((nsim, model.nsensordata))
        self.site_xpos = np.zeros((nsim, model.nsite, 3))
        self.warnings = np.zeros((nsim, len(self._datas[0].warning)), dtype=np.int32)
        self._nstate = mujoco.mj_stateSize(model, STATE)

    def reset(self) -> None:
        for d in self._datas:
            mujoco.mj_resetData(self._model, d)
            mujoco.mj_step1(self._model, d)
        self.ctrl[:] = 0.0
        self.pull()

    def step(self, nstep: int) -> None:
        for d, ctrl in zip(self._datas, self.ctrl, strict=True):
            d.ctrl[:] = ctrl
            for w in range(DIVERGENCE_WARNINGS.start, DIVERGENCE_WARNINGS.stop):
                d.warning[w].number = 0
            mujoco.mj_step(self._model, d, nstep)
            mujoco.mj_step1(self._model, d)  # sensors at the new state, as Batch's mjSTAGE_VEL
        self.pull()

    def get_state(self) -> np.ndarray:
        state = np.empty((len(self._datas), self._nstate))
        for d, row in zip(self._datas, state, strict=True):
            mujoco.mj_getState(self._model, d, row, STATE)
        return state

    def set_state(self, state: np.ndarray) -> None:
        for d, row in zip(self._datas, state, strict=True):
            mujoco.mj_setState(self._model, d, row, STATE)
            mujoco.mj_step1(self._model, d)
        self.ctrl[:] = [d.ctrl for d in self._datas]
        self.pull()

    def pull(self) -> None:
        """The live arrays brought up to date from the copies' ``MjData``."""
        for i, d in enumerate(self._datas):
            self.qpos[i], self.qvel[i], self.sensordata[i] = d.qpos, d.qvel, d.sensordata
            self.ctrl[i] = d.ctrl
            self.site_xpos[i] = d.site_xpos
            for w in range(DIVERGENCE_WARNINGS.start, DIVERGENCE_WARNINGS.stop):
                self.warnings[i, w] = d.warning[w].number

    def data(self, index: int) -> mujoco.MjData:
        data = mujoco.MjData(self._model)
        mujoco.mj_copyData(data, self._model, self._datas[index])
        mujoco.mj_forward(self._model, data)
        return data


class NativeBackend(LoopBackend):
    """One ``MjData`` per simulation, observed, commanded and stepped in C on ``nthread`` threads
    (:mod:`bodies.mujoco.native`); the fused co-simulation calls the same C per system."""

    def __init__(self, model: mujoco.MjModel, index: MuscleIndex, nsim: int, nthread: int):
        super().__init__(model, index, nsim)
        self.nthread = nthread
        self.native = NativeMuscles(model, self._datas, index)
        self._compiled: tuple[int, CompiledBody] | None = None

    def command(self, u: np.ndarray) -> None:
        act = self.index.act
        self.native.command(u)
        self.ctrl[:, act] = [d.ctrl[act] for d in self._datas]

    def step(self, nstep: int) -> None:
        self.native.step(nstep, self.nthread)
        self.pull()

    def observe(self) -> np.ndarray:
        return self.native.observe()

    def compiled(self, nstep: int, finish: Callable[[int, Tensor], None]) -> CompiledBody:
        """The C entry points of control steps of ``nstep`` physics steps
        (:class:`~neurobody.body.CompiledBody`), kept while ``nstep`` stays the same. After each
        fused call, ``finish(physics_steps, failed)`` gets the physics steps it took and the
        copies whose command was not finite."""
        if self._compiled is None or self._compiled[0] != nstep:
            observe, act = self.native.act_address(nstep)
            body = CompiledBody(
                observe,
                act,
                self.native.address,
                self.native.width,
                finish=lambda control_steps, failed: finish(control_steps * nstep, failed),
                threads=self.nthread,
                keep=(self.native,),
            )
            self._compiled = (nstep, body)
        return self._compiled[1]


def make_backend(name: str, model: mujoco.MjModel, index: MuscleIndex, nsim: int, nthread: int) -> Backend:
    """The backend ``name`` (one of :data:`BACKENDS`) of ``nsim`` copies of ``model``."""
    if name not in BACKENDS:
        raise ValueError(f"backend must be 'loop', 'native' or (with mujoco.batch) 'batch', got {name!r}")
    if name == "batch":
        return BatchBackend(model, index, nsim, nthread)
    if name == "native":
        return NativeBackend(model, index, nsim, nthread)
    return LoopBackend(model, index, nsim)
