"""Damage to a muscle body mid-run: :class:`MuscleDamage` events, and the :class:`DamageSchedule`
that puts their gains into the model at the physics steps where they take effect.

Every copy of a batch shares one clock, so a schedule changes all of them at once. The gains
follow the body's own step count (advance, reset, set_state), so any Simulator path and any
replay from a checkpoint see the schedule as the uninterrupted run did.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import mujoco
import numpy as np

from .muscles import MuscleIndex, MuscleMap, MuscleMapError

__all__ = ["DamageSchedule", "MuscleDamage"]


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


class DamageSchedule:
    """The :class:`MuscleDamage` events of one body, applied at their physics steps.

    Applying writes the muscles' gains and biases into ``model`` and their ``scale``, ``damping``
    and ``strength`` into ``index``, in place (the C library reads the index's arrays through
    their addresses); the intact values are those the two hold when the schedule is made.
    """

    def __init__(self, model: mujoco.MjModel, index: MuscleIndex, muscle_map: MuscleMap, physics_dt: float):
        self._model, self._index, self._map, self._dt = model, index, muscle_map, physics_dt
        act = index.act
        self._intact = (
            model.actuator_gainprm[act].copy(),
            model.actuator_biasprm[act].copy(),
            index.scale.copy(),
            index.damping.copy(),
        )
        self.events: tuple[MuscleDamage, ...] = ()
        self._steps: list[int] = []
        self._masks: list[np.ndarray] = []
        self._intact_now = True

    def set(self, schedule: Iterable[MuscleDamage]) -> None:
        """Replace the events (factors of events on the same muscle multiply); nothing is applied
        until :meth:`apply`.

        Raises:
            MuscleMapError: an event names neither a muscle nor a muscle joint of the body.
        """
        events = list(schedule)
        for event in events:
            if not isinstance(event, MuscleDamage):
                raise TypeError(f"a damage schedule holds MuscleDamage events, got {type(event).__name__}")
        events.sort(key=lambda d: d.time)
        masks = [self._mask(event.muscles) for event in events]
        self.events = tuple(events)
        self._steps = [math.ceil(d.time / self._dt - 1e-9) for d in events]
        self._masks = masks

    def _mask(self, names: Iterable[str]) -> np.ndarray:
        muscles, joints = self._map.muscle_names, [p.joint for p in self._map]
        mask = np.zeros(len(muscles), dtype=bool)
        for name in names:
            if name in muscles:
                mask[muscles.index(name)] = True
            elif name in joints:
                mask[2 * joints.index(name) : 2 * joints.index(name) + 2] = True
            else:
                raise MuscleMapError(f"damage names {name!r}, neither a muscle {list(muscles)} nor a joint {joints}")
        return mask

    def next_change(self, step: int) -> int | None:
        """The first physics step after ``step`` at which an event takes effect (``None``: none ahead)."""
        return min((s for s in self._steps if s > step), default=None)

    def apply(self, step: int) -> bool:
        """Put the gains of the schedule at physics step ``step`` into the model and the index;
        whether they changed."""
        if not self.events and self._intact_now:
            return False  # the hot path of an intact body
        strength = np.ones(self._index.n)
        for at, mask, event in zip(self._steps, self._masks, self.events, strict=True):
            if at <= step:
                strength[mask] *= event.factor
        if np.array_equal(strength, self._index.strength):
            return False
        gain, bias, scale, damping = self._intact
        act = self._index.act
        self._model.actuator_gainprm[act] = gain * strength[:, None]
        self._model.actuator_biasprm[act] = bias * strength[:, None]
        np.multiply(scale, strength, out=self._index.scale)
        np.multiply(damping, strength, out=self._index.damping)
        self._index.strength[:] = strength
        self._intact_now = bool((strength == 1).all())
        return True
