"""The paper's published basic-system figures as an objective for :func:`neurobody.calibration.calibrate`.

What Shim & Husbands (2015) publish about the basic system (mu held, learning off):

* Figure 4: two stable attractors at (-2.87, 1.09) and (1.09, -2.87), the in-phase point (0, 0)
  unstable;
* Figure 5's bars: quadrant 3 (region A) the least stable, i.e. the fewest Poincare points;
* Figure 3: the waves stable over most of the mu range (at mu = 0.9), losing stability near the
  maximum (two weakly chaotic attractors near mu = 0.96) and merged into chaos at mu = 1
  (z = 0.41).

:func:`paper_terms` scores one candidate's runs against these; :func:`paper_objective` builds
the batched evaluation: every candidate's grid, in-phase run and fixed-mu runs are one batch of
one circuit, each candidate's parameters per batch element.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import fields

import torch
from torch import Tensor

from ..architectures.paper import PaperConfig
from ..circuit import Circuit
from ..recording import EventLog
from ..simulator import SimulationError, Simulator
from .phase_space import last_points, phase_grid, phase_wander, random_phases, torus_distance, wrap
from .visits import region_index

__all__ = ["PAPER_ATTRACTORS", "FIGURE3_MU", "paper_terms", "paper_objective", "DEFAULT_WEIGHTS"]

#: Figure 4's two stable rotating waves (phi_12, phi_13).
PAPER_ATTRACTORS = ((-2.87, 1.09), (1.09, -2.87))
#: The fixed mu of the Figure 3 runs: stable, weakly chaotic, chaotic.
FIGURE3_MU = (0.9, 0.96, 1.0)
#: The phase change per revolution (rad) above which a run wanders, and the band of the weak
#: chaos near mu = 0.96 (moving, but less than the merged chaos at mu = 1).
WANDER = 0.1
WEAK_BAND = (0.1, 0.8)
CHAOS = 0.5
#: The share of the 10 x 10 torus cells a merged chaotic orbit at mu = 1 visits over the measured
#: half of a run (which holds one point per revolution).
MERGED = 0.25
#: Each term's weight (all terms are in rad or fractions, about 0-1 when far off).
DEFAULT_WEIGHTS = {
    "attractors": 1.0,
    "unconverged": 0.5,
    "in_phase_stable": 0.5,
    "stable_at_0.9": 1.0,
    "weak_chaos_at_0.96": 0.5,
    "chaos_at_1": 1.0,
    "merged_chaos_at_1": 1.0,
    "region_A_not_least": 1.0,
}


def paper_terms(
    grid_events: EventLog,
    grid_initial: Tensor,
    in_phase_events: EventLog,
    fig3_events: EventLog,
    fig3_mu: Tensor,
    duration: float,
) -> dict[str, float]:
    """One candidate's objective terms from its runs' phase events (``values`` = (phi_12, phi_13)
    at CPG 1's zero crossings; ``batch`` indexes the runs of each set from 0).

    Args:
        grid_events: Figure 4's grid at mu = 0; grid_initial: its starting phases ``[G, 2]``.
        in_phase_events: one run from next to (0, 0) at mu = 0.
        fig3_events: runs held at ``fig3_mu`` ``[R]``.
        duration: the length of every run (s); the wander is measured over its second half.

    Returns:
        ``attractors`` (mean distance of each paper attractor to the nearest converged end point,
        rad; pi without any), ``unconverged`` (the fraction of grid runs not at a point),
        ``in_phase_stable`` (1 when the in-phase run stays within 0.3 rad of (0, 0), falling to 0
        at 0.6), ``stable_at_0.9`` (the mean wander above ``WANDER`` at mu = 0.9),
        ``weak_chaos_at_0.96`` (the distance of the wander at 0.96 from ``WEAK_BAND``),
        ``chaos_at_1`` (the mean shortfall of the wander below ``CHAOS`` at mu = 1),
        ``merged_chaos_at_1`` (the relative shortfall of the torus cells visited at mu = 1 below
        ``MERGED``: the paper's single chaotic attractor "briskly wanders around phase space") and
        ``region_A_not_least`` (region A's share of the grid's Poincare points minus the
        smallest share of the other three, when positive).
    """
    g = len(grid_initial)
    last, spread = last_points(grid_events.batch, grid_events.values, g, k=10)
    final, ok = last[:, -1], spread < 0.05
    target = torch.tensor(PAPER_ATTRACTORS, dtype=torch.float64)
    if bool(ok.any()):
        d = torus_distance(final[ok][None], target[:, None]).amin(dim=1)
        attractors = float(d.mean())
    else:
        attractors = float(torch.pi)
    in_last, _ = last_points(in_phase_events.batch, in_phase_events.values, 1, k=1)
    drift = float(torus_distance(in_last[0, -1], torch.zeros(2, dtype=torch.float64)))
    in_phase = 1.0 if drift != drift else min(1.0, max(0.0, (0.6 - drift) / 0.3))
    step, cells = phase_wander(
        fig3_events.batch, fig3_events.time, fig3_events.values, len(fig3_mu), after=duration / 2
    )
    step = torch.nan_to_num(step, nan=0.0)

    def at(mu: float, of: Tensor = step) -> Tensor:
        sel = (fig3_mu - mu).abs() < 1e-9
        return of[sel] if bool(sel.any()) else torch.zeros(1, dtype=torch.float64)

    weak = at(0.96)
    weak_term = (WEAK_BAND[0] - weak).clamp(min=0) + (weak - WEAK_BAND[1]).clamp(min=0)
    late = grid_events.time >= duration / 2
    share = torch.bincount(region_index(wrap(grid_events.values[late])), minlength=4).double()
    share = share / share.sum().clamp(min=1.0)
    return {
        "attractors": attractors,
        "unconverged": float((~ok).double().mean()),
        "in_phase_stable": in_phase,
        "stable_at_0.9": float((at(0.9) - WANDER).clamp(min=0).mean()),
        "weak_chaos_at_0.96": float(weak_term.mean()),
        "chaos_at_1": float((CHAOS - at(1.0)).clamp(min=0).mean()),
        "merged_chaos_at_1": float(((MERGED - at(1.0, cells)) / MERGED).clamp(min=0).mean()),
        "region_A_not_least": float((share[0] - share[1:].min()).clamp(min=0)),
    }


CircuitBuilder = Callable[..., Circuit]


def paper_objective(
    build: CircuitBuilder,
    base: PaperConfig,
    names: Sequence[str],
    grid: int = 4,
    fig3_runs: int = 2,
    revolutions: float = 100.0,
    seed: int = 0,
    simulator: Mapping | None = None,
) -> Callable[[Tensor], dict[str, Tensor]]:
    """The batched evaluation of candidates for :func:`~neurobody.calibration.calibrate`.

    Args:
        build: the circuit builder, ``build(config, initial_phase=..., **body_kwargs)`` (e.g.
            ``massspring_circuit``).
        base: the configuration the candidates change.
        names: the fitted parameters, in the order of the candidates' columns: fields of
            :class:`~neurobody.architectures.PaperConfig` (e.g. ``eps_coupling``, ``delta``,
            ``prestretch``, ``g``, ``ib_sign``, ``spindle_weight``) or the builder's body keywords
            (the mass-spring's ``mass``, ``damping``); each must accept a ``[B]`` tensor.
        grid: Figure 4's grid per axis; fig3_runs: runs per mu of Figure 3.
        revolutions: the length of every run in CPG periods.
        seed: the seed of the grid's deviations and Figure 3's starting phases.
        simulator: more :class:`~neurobody.simulator.Simulator` options (compiled stepping).

    Returns:
        ``evaluate(values [P, len(names)]) -> {term: [P]}`` (:func:`paper_terms`' terms).
    """
    config_fields = {f.name for f in fields(PaperConfig)}
    grid_phases = phase_grid(grid, 0.01, seed)
    in_phase = torch.zeros(1, 3, dtype=torch.float64)
    in_phase[0, 1:] = 0.01
    mus = torch.tensor(FIGURE3_MU, dtype=torch.float64).repeat_interleave(fig3_runs)
    fig3_phases = random_phases(len(mus), seed + 1)
    phases = torch.cat([grid_phases, in_phase, fig3_phases])
    n_grid, per = len(grid_phases), len(phases)
    mu_one = torch.cat([torch.zeros(n_grid + 1, dtype=torch.float64), mus])
    duration = revolutions * base.period
    opts = {"progress": False, **(simulator or {})}

    def evaluate(values: Tensor) -> dict[str, Tensor]:
        values = torch.as_tensor(values, dtype=torch.float64)
        p = len(values)
        changes = {"fixed_mu": mu_one.repeat(p), "learning": 0.0}
        body = {}
        for j, name in enumerate(names):
            column = values[:, j].repeat_interleave(per)
            if name in config_fields:
                changes[name] = column
            else:
                body[name] = column
        circuit = build(base.with_(**changes), initial_phase=phases.repeat(p, 1), **body)
        sim = Simulator(circuit, base.dt, every=10**9, **opts)
        try:
            run = sim.run(circuit.initial_state(p * per), duration)
        except SimulationError:  # a candidate blew up (NaN): each is run alone, the failed one scores NaN
            return _one_by_one(evaluate, values)
        ev = run.events["phase.phase"]
        out: dict[str, list[float]] = {}
        for c in range(p):

            def part(lo: int, hi: int, first: int = c * per) -> EventLog:
                m = (ev.batch >= first + lo) & (ev.batch < first + hi)
                return EventLog(ev.batch[m] - first - lo, ev.time[m], ev.values[m])

            terms = paper_terms(
                part(0, n_grid),
                grid_phases[:, 1:3],
                part(n_grid, n_grid + 1),
                part(n_grid + 1, per),
                mus,
                duration,
            )
            for k, v in terms.items():
                out.setdefault(k, []).append(v)
        return {k: torch.tensor(v, dtype=torch.float64) for k, v in out.items()}

    return evaluate


def _one_by_one(evaluate: Callable[[Tensor], dict[str, Tensor]], values: Tensor) -> dict[str, Tensor]:
    if len(values) == 1:
        return {k: torch.tensor([float("nan")], dtype=torch.float64) for k in DEFAULT_WEIGHTS}
    parts = [evaluate(values[i : i + 1]) for i in range(len(values))]
    return {k: torch.cat([q[k] for q in parts]) for k in parts[0]}
