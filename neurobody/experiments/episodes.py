"""Fixed controllers of a robot evaluated for one episode each, as the batch elements of one
simulator run: what the evolutionary baseline's CMA-ES (:mod:`~neurobody.experiments.evolution`)
asks of the robot, and how one of its vectors maps to a controller.

A robot's muscles come in antagonistic pairs (muscles ``2i`` and ``2i + 1``, each pair's extensor
in antiphase with its flexor, as :func:`~neurobody.experiments.robot_registry.pair_phases` sets
the hand-set gaits). In the ``"open_loop"`` mode (:data:`MODES`) the CPGs' sensory input is cut
(``hold_pattern = True``) so the phase offsets are held for the whole episode; in the
``"closed_loop"`` mode the full architecture runs from those initial phases with each pair's
homosynaptic Ia and II reflex weights of eq 17. Both hold mu at 0 and learn nothing. An episode's
E is eqs (24)-(25)'s performance at steady state, ``speed_scale * |net centre-of-mass
displacement| / time`` over its second half, in whole periods.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

from ..analysis.landscape_learning import initial_state_with_weights
from ..analysis.locomotion import limb_phases
from ..analysis.phase_space import circular_mean
from ..architectures import paper_circuit
from ..body import HeldBody
from ..calibration import FreeParameter
from ..simulator import Simulator
from .robot_engine import robot_config
from .robot_registry import Robot

__all__ = ["EPISODE_KEYS", "MODES", "EpisodeEvaluator", "Episodes", "SearchLayout"]

#: What CMA-ES tunes (see the module docstring).
MODES = ("open_loop", "closed_loop")
#: Records of an episode (every ``every`` neural steps).
EPISODE_KEYS = ("body.com_pos", "phase.phi")
#: The CMA-ES coordinates of a phase are in periods (1 = 2 pi), so one step size fits phases and
#: weights (a weight's coordinate is the unit interval of its range).
_TURN = 2 * math.pi


@dataclass(frozen=True)
class Episodes:
    """The evaluation of a batch of candidates: E ``[B]`` (eqs 24-25 over the episode's second
    half) and the limb phase differences ``[B, L - 1]`` (their circular mean there, rad)."""

    e: Tensor
    limbs: Tensor


class EpisodeEvaluator:
    """Evaluates ``batch`` fixed controllers on ``robot`` for one episode each, as the elements of
    one simulator run (the body and the simulator are built once; every call resets the body).

    Args:
        robot: the robot.
        batch: candidates per call.
        mode: one of :data:`MODES`.
        tau: the CPG time constant (s).
        speed_scale: E per m/s.
        periods: the episode's length in CPG periods.
        control_steps, every, stepping: as :class:`~neurobody.experiments.evolution.EvolutionSettings`'.
    """

    def __init__(
        self,
        robot: Robot,
        batch: int,
        mode: str,
        tau: float,
        speed_scale: float,
        periods: float,
        control_steps: int = 2,
        every: int = 10,
        stepping: str = "fused",
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {mode!r}")
        self.robot, self.batch, self.mode = robot, int(batch), mode
        self.body = robot.make_body(self.batch)
        if self.body.n_muscles % 2:
            raise ValueError(f"{robot.name}: the muscles must come in antagonistic pairs, got {self.body.n_muscles}")
        self.n = self.body.n_muscles
        self.config = robot_config(
            tau, fixed_mu=0.0, learning=0.0, hold_pattern=mode == "open_loop", speed_scale=speed_scale
        )
        self.speed_scale = float(speed_scale)
        interval = self.config.dt * every
        self.duration = round(periods * self.config.period / interval) * interval
        if self.duration <= 0:
            raise ValueError(f"an episode of {periods} periods is shorter than one record interval")
        # whole periods, so that the sway within a stroke does not bias the speed
        window = math.floor(periods / 2) * self.config.period if periods >= 2 else self.duration / 2
        self.window = max(1, round(window / interval)) * interval
        circuit = self._circuit(torch.zeros(self.batch, self.n, dtype=torch.float64))
        self.sim = Simulator(
            circuit,
            self.config.dt,
            record=EPISODE_KEYS,
            every=every,
            control_steps=control_steps,
            body=self.body,
            stepping=stepping,
            progress=False,
        )

    def _circuit(self, phases: Tensor):
        return paper_circuit(HeldBody.like(self.body), self.config, initial_phase=phases)

    def __call__(self, phases: Tensor, weights: Tensor | None = None) -> Episodes:
        """E and limb phases of the controllers with CPG phases ``phases [B, n]`` (rad) and, in
        the closed loop, reflex weights ``weights [B, n, 2n]`` (``None``: the homosynaptic ones)."""
        phases = torch.as_tensor(phases, dtype=torch.float64)
        if phases.shape != (self.batch, self.n):
            raise ValueError(f"phases must be [{self.batch}, {self.n}], got {tuple(phases.shape)}")
        if weights is not None and self.mode == "open_loop":
            raise ValueError("the open loop cuts the sensory loop: reflex weights are not tuned there")
        self.body.reset()
        circuit = self._circuit(phases)
        state = circuit.initial_state(self.batch) if weights is None else initial_state_with_weights(circuit, weights)
        run = self.sim.run(state, self.duration, progress=False)
        t = run.records["time"][0]
        late = t >= t[-1] - self.window - 1e-9
        com = run.records["body", "com_pos"][:, late, :2]
        span = float(t[late][-1] - t[late][0])
        e = self.speed_scale * torch.linalg.vector_norm(com[:, -1] - com[:, 0], dim=-1) / span
        limbs = circular_mean(limb_phases(run.records["phase", "phi"][:, late], self.robot.limb_muscles), dim=1)
        return Episodes(e=e, limbs=limbs)

    def close(self) -> None:
        self.body.close()


@dataclass(frozen=True)
class SearchLayout:
    """How a CMA-ES vector maps to a controller: ``pairs - 1`` relative pair phases (in periods)
    and, in the closed loop, each pair's Ia and II weights (the unit interval of their range)."""

    pairs: int
    mode: str
    weights: tuple[FreeParameter, ...]

    @classmethod
    def of(cls, n_muscles: int, mode: str, weight_range: tuple[float, float]) -> SearchLayout:
        pairs = n_muscles // 2
        names = [f"pair {i} {kind}" for i in range(pairs) for kind in ("Ia", "II")] if mode == "closed_loop" else []
        low, high = weight_range
        return cls(pairs, mode, tuple(FreeParameter(k, low, high, start=min(max(1.0, low), high)) for k in names))

    @property
    def dims(self) -> int:
        return self.pairs - 1 + len(self.weights)

    def start(self, generator: np.random.Generator) -> np.ndarray:
        """A run's start: random phases (as the exploration's random initial phases), the
        weights at their start (the basic system's)."""
        unit = [(p.initial - p.low) / (p.high - p.low) for p in self.weights]
        return np.concatenate([generator.uniform(-0.5, 0.5, self.pairs - 1), unit])

    def bounds(self) -> np.ndarray:
        phases = np.tile([-np.inf, np.inf], (self.pairs - 1, 1))
        return np.vstack([phases, np.tile([0.0, 1.0], (len(self.weights), 1))])

    def phases(self, x: np.ndarray) -> Tensor:
        """CPG phases ``[P, n]``: pair 0 at 0, pair i at ``2 pi x_i``, each extensor in antiphase."""
        pair = np.concatenate([np.zeros((len(x), 1)), _TURN * x[:, : self.pairs - 1]], axis=1)
        flexor = torch.as_tensor(pair, dtype=torch.float64)
        return torch.stack([flexor, flexor + math.pi], dim=-1).reshape(len(x), 2 * self.pairs)

    def reflex_weights(self, x: np.ndarray) -> Tensor | None:
        """Reflex weights ``[P, n, 2n]``: muscle m's own Ia (afferent 2m) and II (2m + 1) weights
        of its pair, every other weight 0 (eq 17's homosynaptic layout, section 4.2)."""
        if not self.weights:
            return None
        low = np.array([p.low for p in self.weights])
        high = np.array([p.high for p in self.weights])
        gains = torch.as_tensor(low + np.clip(x[:, self.pairs - 1 :], 0, 1) * (high - low), dtype=torch.float64)
        n = 2 * self.pairs
        w = torch.zeros(len(x), n, 2 * n, dtype=torch.float64)
        for m in range(n):
            w[:, m, 2 * m] = gains[:, 2 * (m // 2)]
            w[:, m, 2 * m + 1] = gains[:, 2 * (m // 2) + 1]
        return w

    def describe(self, x: np.ndarray) -> dict[str, Any]:
        """A candidate in words: its pair phases (rad, wrapped) and weights by name."""
        phases = self.phases(x[None])[0, ::2]
        out: dict[str, Any] = {"pair_phases_rad": [float(math.remainder(p, _TURN)) for p in phases]}
        w = self.reflex_weights(x[None])
        if w is not None:
            gains = [float(w[0, 2 * i, 4 * i + k]) for i in range(self.pairs) for k in (0, 1)]
            out["reflex_weights"] = dict(zip((p.name for p in self.weights), gains, strict=True))
        return out
