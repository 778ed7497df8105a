"""Any TorchRL environment with continuous actions as an external body of a circuit.

Each action dimension is a joint driven by an antagonistic pair of the paper's muscles (eqs 15-16),
evaluated from the environment's observations at every environment step: the flexor's length is
``L0 - a q`` and the extensor's ``L0 + a q`` for the joint angle ``q`` and moment arm ``a``, with
``L0 = prestretch * r`` (the robots' muscles are pre-stretched to twice their rest length ``r``,
Figure 10's caption); each muscle's tension is ``T = k (l - r) + c ldot`` with the stiffness
``k = k0 + tanh(alpha)`` of eq (16) set by its alpha motor neuron, and the joint's torque
``a (T_flexor - T_extensor)``, divided by ``torque_scale``, is the action (clipped to the action
spec's bounds). The circuit sees per muscle its length, lengthening velocity and Golgi tendon
signal ``S^Ib = (k/k0)((l - r)/r)`` (section 3.2), and the centre-of-mass velocity the map names.

:class:`MuscleMap` is the small declared map from the observations to these signals: for each
action dimension, where its joint angle and angular velocity are in the observation TensorDict.
:func:`dm_control_map` gives it for dm_control's suite models by joint name (through TorchRL's
``DMControlEnv``, e.g. ``cheetah``/``run`` or ``walker``/``walk``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
from tensordict import TensorDictBase
from torch import Tensor
from torchrl.envs import EnvBase

from neurobody.body import ExternalBody

from .mujoco.render import FrameRenderer

__all__ = ["JointSignals", "MuscleMap", "TorchRLBody", "dm_control_map"]

ObsKey = str | tuple[str, ...]


@dataclass(frozen=True)
class JointSignals:
    """Where one actuated joint's angle and angular velocity are in the observations:
    ``observation[key][..., index]``."""

    angle: tuple[ObsKey, int]
    velocity: tuple[ObsKey, int]


@dataclass(frozen=True)
class MuscleMap:
    """The declared map between a TorchRL environment and the paper's muscles.

    Attributes:
        joints: one per action dimension, in the action's order; joint ``j`` has muscles ``2j``
            (flexor) and ``2j + 1`` (extensor).
        com_vel: the observation key and indices of the centre-of-mass velocity (the speed
            performance of eqs 24-25 reads it).
        moment_arm: ``a``, muscle length per radian.
        rest_length: ``r``.
        prestretch: the muscles' length at ``q = 0`` in rest lengths.
        k0: the reference stiffness of eq (16).
        damping: ``c`` of eq (15).
        torque_scale: the joint torque that is one unit of action.
    """

    joints: tuple[JointSignals, ...]
    com_vel: tuple[ObsKey, tuple[int, ...]]
    moment_arm: float = 0.5
    rest_length: float = 1.0
    prestretch: float = 2.0
    k0: float = 1.0
    damping: float = 0.1
    torque_scale: float = 1.0

    def __post_init__(self) -> None:
        if not self.joints:
            raise ValueError("MuscleMap needs at least one joint")
        for name in ("moment_arm", "rest_length", "prestretch", "k0", "torque_scale"):
            if not getattr(self, name) > 0:
                raise ValueError(f"MuscleMap.{name} must be > 0, got {getattr(self, name)}")
        if self.damping < 0:
            raise ValueError(f"MuscleMap.damping must be >= 0, got {self.damping}")

    @property
    def n_muscles(self) -> int:
        return 2 * len(self.joints)

    def _read(self, obs: TensorDictBase, which: str) -> Tensor:
        cols = [obs.get(getattr(j, which)[0])[..., getattr(j, which)[1]] for j in self.joints]
        return torch.stack(cols, dim=-1).to(torch.float64)

    def muscles(self, obs: TensorDictBase) -> tuple[Tensor, Tensor]:
        """The muscle lengths and lengthening velocities ``[B, 2J]`` (flexor, extensor per joint)."""
        q, qd = self._read(obs, "angle"), self._read(obs, "velocity")
        a, rest = self.moment_arm, self.prestretch * self.rest_length
        length = torch.stack((rest - a * q, rest + a * q), dim=-1).flatten(-2)
        velocity = torch.stack((-a * qd, a * qd), dim=-1).flatten(-2)
        return length, velocity

    def stiffness(self, command: Tensor) -> Tensor:
        """Eq (16): ``k = k0 + tanh(command)``."""
        return self.k0 + torch.tanh(command)

    def golgi(self, length: Tensor, command: Tensor) -> Tensor:
        """``S^Ib = (k/k0)((l - r)/r)`` (section 3.2)."""
        return self.stiffness(command) / self.k0 * (length - self.rest_length) / self.rest_length

    def action(self, obs: TensorDictBase, command: Tensor) -> Tensor:
        """The joint torques ``[B, J]`` in action units: ``a (T_flexor - T_extensor) / torque_scale``."""
        length, velocity = self.muscles(obs)
        tension = self.stiffness(command) * (length - self.rest_length) + self.damping * velocity
        pairs = tension.unflatten(-1, (len(self.joints), 2))
        return self.moment_arm * (pairs[..., 0] - pairs[..., 1]) / self.torque_scale

    def com_velocity(self, obs: TensorDictBase) -> Tensor:
        key, index = self.com_vel
        return obs.get(key)[..., list(index)].to(torch.float64)


class TorchRLBody(ExternalBody):
    """A TorchRL environment as the body of a circuit (explicit co-simulation: hold it with
    :class:`~neurobody.body.HeldBody` and pass it as the simulator's ``body``).

    Args:
        env: the environment, batched (``batch_size [B]``, e.g. a ``SerialEnv``) or single
            (``batch_size []``, one body); continuous actions of shape ``[J]``.
        muscle_map: the declared map (:class:`MuscleMap`, e.g. :func:`dm_control_map`).
        control_dt: the environment's step (s); read from a (single) ``DMControlEnv`` when ``None``.

    ``com_pos`` is the integral of the mapped centre-of-mass velocity from the last reset (the
    observations need not hold the position). An environment that signals done stops the run with
    an error (set its time limit beyond the run, e.g. ``DMControlEnv(..., time_limit=math.inf)``).
    """

    def __init__(self, env: EnvBase, muscle_map: MuscleMap, control_dt: float | None = None) -> None:
        self.env, self.map = env, muscle_map
        self.single = len(env.batch_size) == 0
        if not self.single and len(env.batch_size) != 1:
            raise ValueError(f"the environment's batch_size must be [] or [B], got {list(env.batch_size)}")
        self.batch_size = 1 if self.single else int(env.batch_size[0])
        shape = env.action_spec.shape[len(env.batch_size) :]
        if tuple(shape) != (len(muscle_map.joints),):
            raise ValueError(f"the action has shape {tuple(shape)}, the muscle map {len(muscle_map.joints)} joints")
        self.n_muscles = muscle_map.n_muscles
        self.com_dim = len(muscle_map.com_vel[1])
        space = env.action_spec.space
        self._low, self._high = space.low.to(torch.float64), space.high.to(torch.float64)
        self.reset()
        self.control_dt = control_dt if control_dt is not None else float(_dm_control(env).control_timestep())
        self._frames: FrameRenderer | None = None

    @property
    def physics_dt(self) -> float:
        return self.control_dt

    def _batched(self, td: TensorDictBase) -> TensorDictBase:
        return td.unsqueeze(0) if self.single else td

    def reset(self) -> None:
        self._td = self.env.reset()
        self._command = torch.zeros(self.batch_size, self.n_muscles, dtype=torch.float64)
        self._com_pos = torch.zeros(self.batch_size, self.com_dim, dtype=torch.float64)
        self.time = 0.0

    def observe(self) -> dict[str, Tensor]:
        obs = self._batched(self._td)
        length, velocity = self.map.muscles(obs)
        return {
            "length": length,
            "velocity": velocity,
            "ib": self.map.golgi(length, self._command),
            "com_pos": self._com_pos.clone(),
            "com_vel": self.map.com_velocity(obs),
        }

    def advance(self, command: Tensor, duration: float) -> None:
        steps = round(duration / self.control_dt)
        if steps < 1 or not math.isclose(steps * self.control_dt, duration, rel_tol=1e-9, abs_tol=1e-12):
            raise ValueError(
                f"a control step of {duration} s is not a multiple of the environment's {self.control_dt} s"
            )
        self._command = command.detach().to(torch.float64).reshape(self.batch_size, self.n_muscles)
        for _ in range(steps):
            action = self.map.action(self._batched(self._td), self._command).clamp(self._low, self._high)
            td = self._td.clone(recurse=False)
            td.set("action", action[0] if self.single else action.to(self.env.action_spec.dtype))
            out = self.env.step(td)["next"]
            done = self._batched(out).get("done")
            if bool(done.any()):
                raise RuntimeError(
                    f"the environment signalled done at t = {self.time + self.control_dt:g} s (systems"
                    f" {done.reshape(self.batch_size).nonzero().flatten().tolist()}); raise its time limit"
                )
            self._td = out
            self.time += self.control_dt
            self._com_pos = self._com_pos + self.control_dt * self.map.com_velocity(self._batched(out))

    def render(self, width: int = 640, height: int = 480, **options) -> np.ndarray:
        """An RGB frame ``[height, width, 3]`` (uint8) of a single ``DMControlEnv``'s physics, drawn
        as :meth:`~bodies.mujoco.MujocoBody.render` draws (``options``: ``camera``, ``trails``,
        ``trail_colours``, ``trail_width``, ``effects`` of
        :meth:`~bodies.mujoco.render.FrameRenderer.render`)."""
        if not self.single:
            raise ValueError("render draws a single environment; render a batch's systems one by one")
        physics = _dm_control(self.env).physics
        if self._frames is None:
            self._frames = FrameRenderer(physics.model.ptr)
        return self._frames.render(physics.data.ptr, width, height, **options)

    def close(self) -> None:
        """Release the renderers' GL contexts."""
        if self._frames is not None:
            self._frames.close()


def dm_control_map(env: EnvBase, com_joint: str = "rootx", **options) -> MuscleMap:
    """The :class:`MuscleMap` of a planar dm_control suite model whose ``position`` observation is
    ``qpos`` without the root's x and whose ``velocity`` is ``qvel`` (``cheetah``), under TorchRL's
    ``DMControlEnv`` (a ``SerialEnv`` of them takes the same map): each actuator's joint, in action
    order, and the centre-of-mass velocity from ``com_joint``'s velocity. Models observed
    otherwise (``walker``'s body orientations) need a :class:`MuscleMap` written for them.
    ``options`` go to :class:`MuscleMap`."""
    keys = set(env.observation_spec.keys())
    if not {"position", "velocity"} <= keys:
        raise ValueError(f"observations {sorted(keys)} hold no 'position' and 'velocity': write a MuscleMap by hand")
    model = _dm_control(env).physics.model
    if model.joint(0).name != com_joint or int(model.joint(0).qposadr[0]) != 0:
        raise ValueError(f"expected the root joint {com_joint!r} first, left out of 'position'")
    signals = []
    for a in range(model.nu):
        joint = model.joint(int(model.actuator_trnid[a, 0]))
        signals.append(JointSignals(("position", int(joint.qposadr[0]) - 1), ("velocity", int(joint.dofadr[0]))))
    return MuscleMap(tuple(signals), ("velocity", (int(model.joint(com_joint).dofadr[0]),)), **options)


def _dm_control(env: EnvBase):
    """The dm_control environment under a TorchRL ``DMControlEnv``."""
    base = getattr(env, "_env", None)
    if base is None or not hasattr(base, "physics"):
        raise ValueError(f"{type(env).__name__} is not a DMControlEnv: pass control_dt (and a MuscleMap)")
    return base
