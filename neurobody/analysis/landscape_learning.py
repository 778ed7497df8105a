"""Landscape deformation by reflex learning, section 4.4 and Figure 8.

The procedure of section 4.4, step by step:

1. *select a pattern*: a point (phi_12, phi_13) on the torus, either "manually fixed" (e.g. the
   centre of Figure 5's region A, the highest performing but unstable one) or one the system
   entrained to spontaneously on the current landscape (:func:`natural_pattern`);
2. *hold it*: the CPGs start at the pattern's phases with their sensory input disconnected
   (``PaperConfig(hold_pattern=True, fixed_mu=0.0)``), so they run as identical isolated
   oscillators and the phase pattern cannot drift, while the mass moves under that pattern;
3. *learn*: the reflex weights follow eq (11) with the learning rate of eq (12) switched on
   (``mu = 0``), for a fixed time (:func:`learn_reflexes`);
4. *regenerate the landscape*: Figure 4's procedure (a grid of initial phases, mu = 0, learning
   off) with the learnt weights in every grid system (:func:`regenerate_landscapes`);
5. repeat from 1 on the new landscape to get a sequence (:func:`landscape_sequences`): Figure 8's
   A1-A2 keep learning for the manually fixed pattern A, B1-B5 learn each time for the pattern the
   system entrained to on the previous landscape.

Every system of a step (one per sequence, or one per sequence and grid point) is one batch.

Initial state: :meth:`~neurobody.circuit.Circuit.initial_state` sets the filters (the SAM's
running means, the plasticity's target and afferent means) from the circuit's outputs at the start
with the homosynaptic weights; :func:`initial_state_with_weights` replaces the weights and sets
those filters again from the outputs under the new weights, so every run starts as the basic one
does, only with other weights.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import torch
from tensordict import TensorDict
from torch import Tensor

from ..architectures.paper import PaperConfig
from ..blocks.motor import homosynaptic_weights
from ..blocks.performance import landscape as performance_landscape
from ..circuit import Circuit
from ..recording import EventLog
from ..simulator import Simulator
from .phase_space import (
    circular_mean,
    cluster_points,
    density_map,
    last_points,
    phase_grid,
    torus_distance,
    wrap,
)
from .visits import REGIONS, region_index

__all__ = [
    "CircuitBuilder",
    "NEXT_PATTERN_RULES",
    "Landscape",
    "LearningStep",
    "LandscapeSequences",
    "initial_state_with_weights",
    "learn_reflexes",
    "regenerate_landscapes",
    "natural_pattern",
    "landscape_sequences",
]

#: Builds the paper's circuit around a body: ``build(config, initial_phase [B, N])`` (e.g.
#: :func:`neurobody.experiments.massspring.massspring_circuit`).
CircuitBuilder = Callable[[PaperConfig, Tensor], Circuit]
#: How a sequence picks its next pattern: ``"same"`` (learn again for the pattern it started
#: with, e.g. the manually fixed A of Figure 8A1-A2) or ``"natural"`` (the pattern the system
#: entrained to on the landscape just made, :func:`natural_pattern`; Figure 8B1-B5).
NEXT_PATTERN_RULES = ("same", "natural")


@dataclass(frozen=True)
class Landscape:
    """One attractor landscape (Figure 4's procedure) for one set of reflex weights.

    Attributes:
        weights: the reflex weights of every grid system ``[n, 2n]``.
        initial: the grid's initial phases (phi_12, phi_13) ``[G, 2]``.
        points: the Poincare points (the phases of CPG 2 and 3 each time CPG 1 crosses its zero
            phase) ``[M, 2]``, wrapped to ``[-pi, pi)``.
        times: their times ``[M]`` (s).
        system: the grid index of each point ``[M]``.
        final: the last point of each run ``[G, 2]`` (NaN for a run without points).
        spread: the circular spread of each run's last ``k`` points ``[G]`` (a converged run has
            a small spread; see :func:`~neurobody.analysis.phase_space.last_points`).
        duration: the length of each run (s).
    """

    weights: Tensor
    initial: Tensor
    points: Tensor
    times: Tensor
    system: Tensor
    final: Tensor
    spread: Tensor
    duration: float

    @classmethod
    def from_events(cls, events: EventLog, initial: Tensor, weights: Tensor, duration: float, k: int = 10) -> Landscape:
        """The landscape of a grid's run from its phase monitor's events (``"phase.phase"``) of
        exactly the grid's systems: system ``i`` started at ``initial[i]`` (phi_12, phi_13)
        ``[G, 2]``, with reflex weights ``weights [n, 2n]``, for ``duration`` s. ``final`` and
        ``spread`` come from the last ``k`` points of each run (:func:`last_points`); use
        :meth:`~neurobody.recording.Run.select` to take a grid out of a larger batch."""
        last, spread = last_points(events.batch, events.values, len(initial), k=k)
        return cls(
            weights=weights.clone(),
            initial=initial.clone(),
            points=wrap(events.values),
            times=events.time.clone(),
            system=events.batch.clone(),
            final=last[:, -1].clone(),
            spread=spread.clone(),
            duration=duration,
        )

    def converged(self, tolerance: float = 0.05) -> Tensor:
        """Which runs ended at a point attractor (their last points within ``tolerance`` rad) ``[G]``."""
        return self.spread < tolerance

    def density(self, bins: int = 40) -> Tensor:
        """The density of Poincare points per bin (Figure 4B's stability map) ``[bins, bins]``."""
        return density_map(self.points, bins)

    def region_share(self, after: float = 0.0) -> dict[str, float]:
        """The fraction of the Poincare points (after time ``after``) in each region A-D: Figure
        5's bars, "the total sum of the values at all points in each quadrant", normalised."""
        pts = self.points[self.times >= after]
        counts = torch.bincount(region_index(pts), minlength=len(REGIONS)).double()
        total = max(float(counts.sum()), 1.0)
        return {r: float(c) / total for r, c in zip(REGIONS, counts, strict=True)}

    def converged_regions(self, tolerance: float = 0.05) -> dict[str, int]:
        """The number of runs converged to a point attractor in each region A-D."""
        ok = self.converged(tolerance)
        counts = torch.bincount(region_index(self.final[ok]), minlength=len(REGIONS))
        return {r: int(c) for r, c in zip(REGIONS, counts, strict=True)}

    def ended_near(self, point: Sequence[float] = (0.0, 0.0), radius: float = 0.3) -> Tensor:
        """Which runs ended within ``radius`` rad of ``point`` (the in-phase point by default),
        converged or not ``[G]``."""
        return torus_distance(self.final, torch.as_tensor(point, dtype=self.final.dtype)) < radius

    def drift(self) -> Tensor:
        """How far each run's last point lies from its start (rad; NaN without points) ``[G]``."""
        return torus_distance(self.final, self.initial)

    def attractors(self, tolerance: float = 0.05, radius: float = 0.3) -> list[dict]:
        """Clusters of the converged end points (centre and number of runs), largest first."""
        ok = self.converged(tolerance)
        if not bool(ok.any()):
            return []
        return [{"center": c["center"], "count": c["count"]} for c in cluster_points(self.final[ok], radius)]


@dataclass(frozen=True)
class LearningStep:
    """One step of a sequence: learning for a held pattern, then the landscape it makes.

    Attributes:
        pattern: the pattern selected and held (phi_12, phi_13) (rad).
        held_phi: the phases measured while it was held (their circular mean; equal to
            ``pattern`` up to the read-out, since nothing can move them).
        weights_before: the reflex weights learning started from ``[n, 2n]``.
        weights_after: the learnt weights ``[n, 2n]``.
        landscape: the landscape regenerated with ``weights_after``.
    """

    pattern: tuple[float, float]
    held_phi: tuple[float, float]
    weights_before: Tensor
    weights_after: Tensor
    landscape: Landscape


@dataclass(frozen=True)
class LandscapeSequences:
    """Figure 8: the basic landscape ``base`` (homosynaptic weights, Figure 8S) and one list of
    :class:`LearningStep` per sequence, with the rule each sequence used."""

    base: Landscape
    sequences: list[list[LearningStep]]
    rules: list[str]


def initial_state_with_weights(circuit: Circuit, weights: Tensor) -> TensorDict:
    """The circuit's initial state for ``B`` systems with reflex weights ``weights [B, n, 2n]``.

    The weights replace the homosynaptic ones of :meth:`Circuit.initial_state`, and every block's
    ``refine_initial_state`` runs again on the outputs under the new weights, so the filters
    whose inputs depend on them (the SAM's running means of ``s`` and ``I``, through the Ib signal
    and eq 16's stiffness; the plasticity's target mean, eq 11's alpha) start at their inputs'
    values, as they do for the basic system.
    """
    if weights.dim() != 3:
        raise ValueError(f"weights must be [B, n, 2n], got shape {tuple(weights.shape)}")
    batch = int(weights.shape[0])
    state = circuit.initial_state(batch)
    current = state["plasticity", "w"]
    if weights.shape != current.shape:
        raise ValueError(f"weights must have shape {tuple(current.shape)}, got {tuple(weights.shape)}")
    state["plasticity", "w"] = weights.to(dtype=current.dtype, device=current.device)
    yc, yd = circuit.pack(state)
    views = circuit.unpack(yc, yd)
    outputs = circuit.evaluate(views, yc)
    refined = {
        b: block.refine_initial_state(views[b], circuit.inputs_of(b, outputs, yc))
        for b, block in circuit.blocks.items()
    }
    return TensorDict(
        {b: TensorDict({k: v.clone() for k, v in s.items()}, batch_size=[batch]) for b, s in refined.items() if s},
        batch_size=[batch],
    )


def _initial_phases(pattern: Tensor) -> Tensor:
    """CPG starting phases ``[P, 3]`` (CPG 1 at 0) for patterns ``[P, 2]``."""
    return torch.cat([torch.zeros(len(pattern), 1, dtype=torch.float64), pattern.double()], dim=1)


def _quiet(simulator: Mapping[str, Any], chunk_default: int = 50) -> dict[str, Any]:
    """Simulator options for a run that records nothing: one sample at the start only."""
    options = dict(simulator)
    chunk = int(options.get("chunk", chunk_default))
    options.setdefault("every", chunk * 10**6)
    return options


def learn_reflexes(
    build: CircuitBuilder,
    config: PaperConfig,
    patterns: Tensor,
    weights: Tensor | None = None,
    periods: float = 30.0,
    dt: float | None = None,
    simulator: Mapping[str, Any] | None = None,
) -> tuple[Tensor, Tensor]:
    """Steps 2-3: hold each pattern and learn the reflex weights for it (section 4.4, eqs 11-12).

    Args:
        build: the circuit builder (e.g. ``massspring_circuit``).
        config: the readings; the held circuit is ``config`` with ``hold_pattern=True``,
            ``fixed_mu=0`` and ``learning=1``.
        patterns: the patterns (phi_12, phi_13) to hold ``[P, 2]`` (rad), one system each.
        weights: the weights learning starts from ``[P, n, 2n]``; homosynaptic by default.
        periods: how long to learn, in CPG periods (the paper: "until either all weights are
            converged or a certain time limit is reached").
        dt: the step (default ``config.dt``).
        simulator: more :class:`~neurobody.simulator.Simulator` options (``compile``,
            ``chunk``, ``progress``).

    Returns:
        ``(weights [P, n, 2n], held_phi [P, 2])``: the learnt weights and the circular mean of the
        phases measured while held.
    """
    patterns = torch.as_tensor(patterns, dtype=torch.float64).reshape(-1, 2)
    held = config.with_(hold_pattern=True, fixed_mu=0.0, learning=1.0)
    circuit = build(held, _initial_phases(patterns))
    state = circuit.initial_state(len(patterns)) if weights is None else initial_state_with_weights(circuit, weights)
    sim = Simulator(circuit, dt or config.dt, **_quiet(simulator or {}))
    run = sim.run(state, periods * config.period)
    ev = run.events["phase.phase"]
    held_phi = torch.stack(
        [
            circular_mean(ev.values[ev.batch == b], dim=0) if bool((ev.batch == b).any()) else patterns[b]
            for b in range(len(patterns))
        ]
    )
    return run.state["plasticity", "w"].clone(), held_phi


def _grid_circuit(build: CircuitBuilder, config: PaperConfig, phases: Tensor, copies: int) -> Circuit:
    return build(config.with_(fixed_mu=0.0, learning=0.0), phases.repeat(copies, 1))


def _run_landscapes(
    sim: Simulator, weights: Tensor, phases: Tensor, revolutions: float, period: float, k: int = 10
) -> list[Landscape]:
    """Run ``P`` landscapes (one per weight set ``[P, n, 2n]``) as one batch on ``sim``'s grid circuit."""
    grid = phases.shape[0]
    copies = int(weights.shape[0])
    state = initial_state_with_weights(sim.circuit, weights.repeat_interleave(grid, dim=0))
    duration = revolutions * period
    run = sim.run(state, duration)
    return [
        Landscape.from_events(
            run.select(c * grid, (c + 1) * grid).events["phase.phase"], phases[:, 1:3], weights[c], duration, k
        )
        for c in range(copies)
    ]


def regenerate_landscapes(
    build: CircuitBuilder,
    config: PaperConfig,
    weights: Tensor,
    grid: int = 20,
    revolutions: float = 300.0,
    xi: float = 0.01,
    seed: int = 0,
    dt: float | None = None,
    simulator: Mapping[str, Any] | None = None,
) -> list[Landscape]:
    """Step 4: Figure 4's landscape for each weight set ``[P, n, 2n]`` (all ``P x grid^2`` runs
    one batch; mu = 0, learning off, the CPGs' sensory input connected).

    Args:
        build: the circuit builder (e.g. ``massspring_circuit``).
        config: the readings (``fixed_mu`` and ``learning`` are overridden: 0 and 0).
        weights: the reflex weights ``[P, n, 2n]``.
        grid: grid points per axis (the paper: 20).
        revolutions: the run length in CPG periods (the paper: > 300).
        xi: the standard deviation of each grid point's random deviation (rad).
        seed: the seed of those deviations.
        dt: the step (default ``config.dt``).
        simulator: more :class:`~neurobody.simulator.Simulator` options.
    """
    phases = phase_grid(grid, xi, seed)
    circuit = _grid_circuit(build, config, phases, int(weights.shape[0]))
    sim = Simulator(circuit, dt or config.dt, **_quiet(simulator or {}))
    return _run_landscapes(sim, weights, phases, revolutions, config.period)


def natural_pattern(landscape: Landscape, config: PaperConfig, tolerance: float = 0.05) -> tuple[float, float]:
    """The pattern a sequence learns for next under the ``"natural"`` rule: among the point
    attractors the grid's runs entrained to spontaneously, the one of highest performance on
    ``config``'s landscape (eq 20), as an exploration would select it (it is stabilised only if
    its performance beats the desired level). Without any converged run, the end point of the
    run whose last points spread least."""
    centers = torch.as_tensor(config.centers, dtype=torch.float64)
    heights = torch.as_tensor(config.heights, dtype=torch.float64)
    clusters = landscape.attractors(tolerance)
    if clusters:
        pts = torch.tensor([c["center"] for c in clusters], dtype=torch.float64)
    else:
        spread = torch.nan_to_num(landscape.spread, nan=math.inf)
        pts = landscape.final[int(spread.argmin())][None]
    p = performance_landscape(pts, centers, heights, config.variance)
    best = pts[int(p.argmax())]
    return float(best[0]), float(best[1])


def landscape_sequences(
    build: CircuitBuilder,
    config: PaperConfig,
    starts: Sequence[tuple[float, float] | None],
    rules: Sequence[str],
    steps: int = 2,
    grid: int = 20,
    revolutions: float = 300.0,
    learn_periods: float = 30.0,
    xi: float = 0.01,
    seed: int = 0,
    dt: float | None = None,
    simulator: Mapping[str, Any] | None = None,
    log: Callable[[str], None] | None = None,
) -> LandscapeSequences:
    """Figure 8: sequences of landscapes deformed by learning for selected patterns (section 4.4).

    The basic landscape (homosynaptic weights, Figure 8S) is generated first. Then, ``steps``
    times, every sequence holds its pattern and learns from its current weights
    (:func:`learn_reflexes`), and the landscapes are regenerated with the learnt weights
    (:func:`regenerate_landscapes`); all sequences are one batch at each stage.

    Args:
        build: the circuit builder (e.g. ``massspring_circuit``).
        config: the readings.
        starts: each sequence's first pattern (phi_12, phi_13), or ``None`` for the natural
            pattern of the basic landscape (:func:`natural_pattern`).
        rules: each sequence's rule for the next pattern (:data:`NEXT_PATTERN_RULES`).
        steps: learning steps per sequence.
        grid, revolutions, xi, seed: Figure 4's grid (see :func:`regenerate_landscapes`).
        learn_periods: the learning time per step, in CPG periods.
        dt: the step (default ``config.dt``).
        simulator: more :class:`~neurobody.simulator.Simulator` options.
        log: called with a line of progress after each stage.
    """
    if len(starts) != len(rules) or not starts:
        raise ValueError("give one start and one rule per sequence")
    for r in rules:
        if r not in NEXT_PATTERN_RULES:
            raise ValueError(f"unknown rule {r!r}; choose one of {', '.join(NEXT_PATTERN_RULES)}")
    say = log or (lambda _line: None)
    options = simulator or {}
    dt = dt or config.dt
    copies = len(starts)
    phases = phase_grid(grid, xi, seed)
    grid_sim = Simulator(_grid_circuit(build, config, phases, copies), dt, **_quiet(options))
    n = grid_sim.circuit.blocks["plasticity"].n
    weights = homosynaptic_weights(n).expand(copies, -1, -1).clone()
    # every copy of the basic landscape is the same run; the first stands for Figure 8S
    base = _run_landscapes(grid_sim, weights, phases, revolutions, config.period)[0]
    say(f"basic landscape: {len(base.points)} Poincare points, attractors {base.attractors()[:2]}")
    patterns = [start if start is not None else natural_pattern(base, config) for start in starts]
    sequences: list[list[LearningStep]] = [[] for _ in starts]
    for step in range(steps):
        learnt, held = learn_reflexes(
            build, config, torch.tensor(patterns, dtype=torch.float64), weights, learn_periods, dt, options
        )
        landscapes = _run_landscapes(grid_sim, learnt, phases, revolutions, config.period)
        for s in range(copies):
            sequences[s].append(
                LearningStep(
                    pattern=(float(patterns[s][0]), float(patterns[s][1])),
                    held_phi=(float(held[s, 0]), float(held[s, 1])),
                    weights_before=weights[s].clone(),
                    weights_after=learnt[s].clone(),
                    landscape=landscapes[s],
                )
            )
            if rules[s] == "natural":
                patterns[s] = natural_pattern(landscapes[s], config)
        weights = learnt
        say(
            f"step {step + 1}/{steps}: max |w - w_homosynaptic| "
            + ", ".join(f"{float((learnt[s] - base.weights).abs().max()):.3f}" for s in range(copies))
        )
    return LandscapeSequences(base=base, sequences=sequences, rules=list(rules))
