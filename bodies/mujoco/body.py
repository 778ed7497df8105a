"""The MuJoCo muscle body: an MJCF model with antagonistic muscle pairs as an external body."""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence

import mujoco
import numpy as np
import torch
from torch import Tensor

from neurobody.body import BODY_OUTPUTS, CompiledBody, ExternalBody

from .backends import STATE, BodyUnstableError, NativeBackend, default_backend, make_backend
from .damage import DamageSchedule, MuscleDamage
from .model import INTEGRATORS, ModelSource, compile_spec, load_spec
from .muscles import MuscleIndex, MuscleMap, MuscleMapError, MuscleSpec, add_muscles, default_root, resolve_muscles
from .render import FrameRenderer

__all__ = ["MujocoBody"]

_IB_KINDS = ("tension", "force")


class MujocoBody(ExternalBody):
    """An MJCF model with antagonistic muscle pairs on some joints, as an external body.

    Args:
        model: a path to an MJCF file, an MJCF XML string, an ``mjcf.RootElement`` or an ``MjSpec``.
        muscles: a :class:`~bodies.mujoco.muscles.MuscleMap`, or a sequence of
            :class:`~bodies.mujoco.muscles.MuscleSpec` or joint names.
        batch_size: ``B``, the number of independent copies stepped together.
        assets: files the MJCF refers to (``{name: bytes}``), beside those an ``mjcf`` model has.
        timestep: the physics step (s); ``None`` keeps the model's.
        integrator: ``"RK4"`` (default), ``"Euler"``, ``"implicit"`` or ``"implicitfast"``. RK4,
            as the paper (section 4.1); the first-order ones let the internal muscle forces alone
            drift a free-floating body (an integrator artefact measured on the swimmer).
        k0: the reference stiffness ``k0`` of eq 16.
        stiffness_scale, damping: defaults for the pairs' ``MuscleSpec`` fields.
        ib: the Ib signal of pairs without an ``ib_joint``: ``"tension"`` (default), eq 4's
            normalised tension ``S^Ib = (k / k0) (L - r) / r``, positive when stretched; or
            ``"force"``, the actuator force as MuJoCo reports it (N m, negative when pulling).
        root_body: the body whose subtree's centre of mass is ``com_pos``/``com_vel``; ``None``
            takes the top-level body that holds the muscle joints.
        nthread: threads of the batch (``None``: one per core, at most ``B``).
        backend: ``"native"`` (one ``MjData`` per copy, observed and stepped in C,
            :mod:`bodies.mujoco.native`; needs a C++ compiler), ``"batch"``
            (:class:`mujoco.batch.Batch`) or ``"loop"`` (one ``MjData`` per copy, stepped from
            Python); ``None``: :func:`~bodies.mujoco.backends.default_backend`.
            Only ``"native"`` gives :meth:`compiled`, with which a fused simulator runs the
            physics inside its own loop (``Simulator(stepping="fused")``). The backends agree
            to rounding (``ctrl = tanh(command)`` is NumPy's tanh in the first two, C's in the
            last), so a chaotic run's details depend on the backend.

    Actuators the model already has keep ``ctrl = 0``. ``model`` (the compiled ``MjModel``),
    ``physics_dt``, ``muscle_names`` and ``muscle_map`` (with every default filled in) describe
    the result.
    """

    com_dim = 3

    def __init__(
        self,
        model: ModelSource,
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
        if integrator.lower() not in INTEGRATORS:
            raise ValueError(f"unknown integrator {integrator!r}; choose from {sorted(INTEGRATORS)}")
        backend = backend or default_backend()
        requested = muscles if isinstance(muscles, MuscleMap) else MuscleMap(tuple(muscles))
        if not len(requested):
            raise MuscleMapError("the muscle map names no joint")
        self.batch_size = int(batch_size)
        self.n_muscles = requested.n_muscles
        self.k0 = float(k0)
        self.ib_kind = ib
        self.integrator = integrator

        spec, self.source = load_spec(model, assets)
        if timestep is not None:
            spec.option.timestep = float(timestep)
        spec.option.integrator = INTEGRATORS[integrator.lower()]
        base = compile_spec(spec, self.source)
        self.muscle_map = MuscleMap(resolve_muscles(base, requested, self.source, stiffness_scale, damping))
        self.root_body = root_body or default_root(base, self.muscle_map)
        if mujoco.mj_name2id(base, mujoco.mjtObj.mjOBJ_BODY, self.root_body) < 0:
            raise MuscleMapError(f"root_body {self.root_body!r} is not a body of {self.source}")
        add_muscles(spec, self.muscle_map, self.k0, self.root_body)
        self.model = compile_spec(spec, self.source)
        self.physics_dt = float(self.model.opt.timestep)
        self._index = MuscleIndex.of(self.model, self.muscle_map, self.k0, ib == "force")
        self._damage = DamageSchedule(self.model, self._index, self.muscle_map, self.physics_dt)

        nthread = min(os.cpu_count() or 1, self.batch_size) if nthread is None else int(nthread)
        self._sim = make_backend(backend, self.model, self._index, self.batch_size, nthread)
        self._frames = FrameRenderer(self.model)
        self.reset()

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
        self._sim.command(u)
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
        if not isinstance(self._sim, NativeBackend):
            return None
        nstep = self._physics_steps(duration)
        body = self._sim.compiled(nstep, self._finish_compiled)
        upcoming = self._damage.next_change(self._steps)
        return body, (None if upcoming is None else (upcoming - self._steps) // nstep)

    def _finish_compiled(self, physics_steps: int, failed: Tensor) -> None:
        """After a fused call took ``physics_steps`` physics steps: the copies' arrays, the clock
        and the damage schedule brought up to date; the body's error where a copy failed."""
        self._steps += physics_steps
        self._sim.pull()
        bad = np.flatnonzero(failed.numpy())
        if bad.size:
            self._check_stable()
            raise ValueError(f"command is not finite in batch elements {bad.tolist()}")
        self._sync_damage()

    def _check_stable(self) -> None:
        bad = self._sim.unstable()
        if bad.size:
            raise BodyUnstableError(
                bad,
                f"the simulation diverged (NaN or huge qpos/qvel/qacc) in batch elements {bad.tolist()} "
                f"by t = {self.time:.4f} s; MuJoCo reset them. Reduce the timestep ({self.physics_dt} s, "
                f"integrator {self.integrator}) or the muscle stiffness or damping.",
            )

    def muscle_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Muscle lengths ``L``, lengthening velocities ``dL/dt`` and controls ``tanh(alpha)``, each ``[B, N]``."""
        return self._index.state(self._sim.qpos, self._sim.qvel, self._sim.ctrl)

    def muscle_force(self) -> np.ndarray:
        """The actuator force of every muscle, eq 15 as MuJoCo evaluates it, ``[B, N]``."""
        return self._index.force(*self.muscle_state())

    def observe(self) -> dict[str, Tensor]:
        """Muscle ``length``, ``velocity``, ``ib`` ``[B, N]``; the root subtree's ``com_pos``, ``com_vel`` ``[B, 3]``.

        ``ib`` is eq 4's ``S^Ib`` (or the actuator force), or for pairs with an ``ib_joint`` that
        joint's angle times the muscle's gear and the pair's ``ib_joint_sign``. The tensors are
        float64 views of one fresh array.
        """
        n = self.n_muscles
        flat = torch.from_numpy(self._sim.observe())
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
        expected = (self.batch_size, mujoco.mj_stateSize(self.model, STATE))
        if state.shape != expected:
            raise ValueError(f"state has shape {state.shape}, expected {expected}")
        if not np.allclose(state[:, 0], state[0, 0]):
            raise ValueError("the copies of a batch share one clock; got states of different times")
        self._sim.set_state(state)
        self._steps = round(float(state[0, 0]) / self.physics_dt)
        self._sync_damage()

    # ------------------------------------------------------------------ damage
    @property
    def damage(self) -> tuple[MuscleDamage, ...]:
        """The damage schedule, in time order (empty: an intact body)."""
        return self._damage.events

    def set_damage(self, schedule: Iterable[MuscleDamage]) -> MujocoBody:
        """Replace the damage schedule (see :class:`~bodies.mujoco.damage.MuscleDamage`; factors
        of events on the same muscle multiply) and apply it at the current time; returns the body.

        Raises:
            MuscleMapError: an event names neither a muscle nor a muscle joint of this body.
        """
        self._damage.set(schedule)
        self._sync_damage()
        return self

    def strength(self) -> np.ndarray:
        """Each muscle's strength factor now, ``[N]`` (1: intact)."""
        return self._index.strength.copy()

    def _sync_damage(self) -> None:
        if self._damage.apply(self._steps):
            self._sim.actuators_changed()

    def _step_through_damage(self, nstep: int) -> None:
        """``nstep`` physics steps, split at the schedule's events so that each takes effect at its step."""
        while nstep:
            upcoming = self._damage.next_change(self._steps)
            part = nstep if upcoming is None else min(upcoming - self._steps, nstep)
            self._sim.step(part)
            self._steps += part
            self._check_stable()
            self._sync_damage()
            nstep -= part

    # ------------------------------------------------------------------ rendering
    def render(self, index: int = 0, width: int = 640, height: int = 480, **options) -> np.ndarray:
        """An RGB frame ``[height, width, 3]`` (uint8) of batch element ``index`` (``MUJOCO_GL=egl``
        by default); ``options`` (``camera``, ``trails``, ``trail_colours``, ``trail_width``,
        ``effects``) as :meth:`~bodies.mujoco.render.FrameRenderer.render`
        takes them, e.g. trails of past :meth:`site_positions` (Figures 13 and 16)."""
        return self._frames.render(self._sim.data(index), width, height, **options)

    def close(self) -> None:
        """Release the renderers' GL contexts."""
        self._frames.close()

    def __enter__(self) -> MujocoBody:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
