"""Chaotic exploration of the mass-spring system, without and with reflex learning (sections
4.3-4.4, Figures 6-9), the claims' verdicts and Figure 8's landscape deformation.

The basic system (homosynaptic unit reflex weights, learning off) and the system with reflex
learning (eqs 11-12) explore the paper's performance landscape (eqs 20-23) through the
performance-driven bifurcation of eqs (8)-(10). ``seeds`` systems of each kind start from random
phases (a seeded generator; seed ``i`` of both kinds starts from the same phases) and all are
stepped together as one batch (``PaperConfig.learning`` a 0/1 tensor per system).

A *visit* is a stretch of the stable regime (mu < 0.001), assigned to the quadrant A-D holding
most of its samples (:mod:`neurobody.analysis.visits`). The first :data:`WARMUP_PERIODS` periods
(before the first phase measurement) are left out of the statistics.
"""

from __future__ import annotations

import csv
import json
import math
import textwrap
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ..analysis import (
    REGIONS,
    LandscapeSequences,
    Visit,
    find_visits,
    landscape_sequences,
    performance_histograms,
    random_phases,
    region_statistics,
    residence,
    stable_points,
)
from ..analysis.plotting import (
    plot_epoch_time_course,
    plot_landscape_sequences,
    plot_performance_histograms,
    plot_region_bars,
    plot_visits_map,
)
from ..architectures import PaperConfig
from ..blocks.constants import EPS_STABLE, PERIOD
from ..blocks.performance import PAPER_CENTERS
from ..recording import Run
from ..simulator import Simulator
from .claims import claim_d, claim_e, claim_f, claims_table, mechanism_test
from .massspring import massspring_circuit
from .results import Result, unsaved
from .runs import DEFAULT_STEPPING, Stepping, reusable, run_batch

__all__ = [
    "DEFAULT_PRESET",
    "KINDS",
    "MAIN_JOB",
    "QUICK",
    "LOCK_PERIODS",
    "PAPER_SCALE",
    "RECORD",
    "WARMUP_PERIODS",
    "ExplorationSettings",
    "ExplorationStudy",
    "analyse",
    "confirm_locks",
    "exploration_claims",
    "judge_run",
    "rejudge",
    "explore",
    "exploration_study",
    "figure8",
    "plot_exploration_figures",
    "pooled",
    "pooled_kinds",
    "write_visits",
]

RECORD = [
    "controller.mu",
    "controller.E_d",
    "controller.z",
    "performance.E",
    "performance.P",
    "phase.phi",
    "plasticity.w",
]
KINDS = ("basic", "learning")
#: the statistics leave out the start, before the phase monitor's first measurement
WARMUP_PERIODS = 2.0
#: a system is locked for good when it entered the stable regime for the last time at least this
#: many periods (or a tenth of the run, if shorter) before the end and never left again: a visit
#: still under way at the end is not a lock
LOCK_PERIODS = 100.0


@dataclass(frozen=True)
class ExplorationSettings:
    """The sizes of the exploration study (the defaults: a small study of a few minutes).

    Attributes:
        periods: run length in CPG periods per system.
        seeds: systems of each kind (basic, learning).
        seed: seed of the initial phases and of Figure 8's grid.
        every: sample the logs every this many steps.
        figure8: also run Figure 8's landscape deformation.
        fig8_grid: Figure 8's grid points per axis (the paper: 20).
        fig8_revolutions: Figure 8's landscape run length in periods (the paper: > 300).
        fig8_learn: learning time per step in periods.
        fig8_steps: learning steps per sequence (the paper: 2 for A, 5 for B).
        fig8_sequences: independent Figure 8 runs (grid seeds ``seed * fig8_sequences + k``), each with
            one sequence of each kind, for claim (f)'s interval.
        lock_check: periods a system that ends the run in the stable regime is stepped on, to
            confirm its lock (0: no check).
        epoch_system: Figure 6's system (``None``: the one with most visits).
    """

    periods: float = 400.0
    seeds: int = 2
    seed: int = 0
    every: int = 20
    figure8: bool = True
    fig8_grid: int = 6
    fig8_revolutions: float = 40.0
    fig8_learn: float = 30.0
    fig8_steps: int = 2
    fig8_sequences: int = 8
    lock_check: float = 1000.0
    epoch_system: int | None = None

    def __post_init__(self) -> None:
        if min(self.seeds, self.fig8_steps, self.fig8_grid, self.every, self.fig8_sequences) < 1:
            raise ValueError("seeds, every, fig8_grid, fig8_steps and fig8_sequences must be >= 1")
        if self.lock_check < 0:
            raise ValueError(f"lock_check must be >= 0 periods, got {self.lock_check}")
        if self.periods <= WARMUP_PERIODS + 1:
            raise ValueError(
                f"periods must exceed {WARMUP_PERIODS + 1:g} (the statistics leave out the first {WARMUP_PERIODS:g})"
            )
        if self.epoch_system is not None and not 0 <= self.epoch_system < 2 * self.seeds:
            raise ValueError(f"epoch_system must be in [0, {2 * self.seeds}), got {self.epoch_system}")


#: the main job's size (``recipes/massspring_explore.py`` with no options): 16 + 16 systems x 10^4
#: periods, Figure 8 eight times on a 6 x 6 grid, about four minutes on 2 cores (8 + 8 x 6000
#: periods gave verdicts that changed with the seed)
MAIN_JOB = ExplorationSettings(periods=10000.0, seeds=16, every=100)
#: a tiny size for tests: seconds, verdicts without meaning
QUICK = ExplorationSettings(
    periods=30.0,
    seeds=2,
    every=20,
    fig8_grid=2,
    fig8_revolutions=6.0,
    fig8_learn=3.0,
    fig8_steps=1,
    fig8_sequences=2,
    lock_check=10.0,
)
#: the paper's scale: 1.25e5 periods per system (> 1.2e5), 16 systems of each kind, samples every
#: 100 steps, Figure 8 on a 20 x 20 grid for 300 revolutions, 5 learning steps
PAPER_SCALE = ExplorationSettings(
    periods=1.25e5, seeds=16, every=100, fig8_grid=20, fig8_revolutions=300.0, fig8_learn=100.0, fig8_steps=5
)
#: the mass-spring recipes' default configuration (a name of :data:`~neurobody.architectures.paper.PRESETS`)
DEFAULT_PRESET = "authors_aspiration"


@dataclass
class ExplorationStudy(Result):
    """The exploration study's result (``summary.json`` of ``recipes/massspring_explore.py``):
    per system kind and seed, visit counts and durations per region, residence, max E, the
    fraction of time in A, max |w|, whether exploration stopped for good; the pooled statistics of
    each kind; whether the mechanism works at all and the claims (d)-(f) with their numbers; wall
    times and system-steps per second.

    Not saved (the figures' data): ``visits`` per system, ``data`` (the analysed records),
    ``pooled`` (:func:`pooled_kinds`), ``landscapes`` (Figure 8's) and ``note`` (the
    configuration's departures from the printed model, for the figure titles)."""

    configuration: str
    config: dict[str, Any]
    departures: dict[str, dict[str, Any]]
    periods: float
    seeds: int
    seed: int
    every: int
    warmup_periods: float
    initial_phases: list[list[float]]
    exploration: dict[str, Any]
    systems: list[dict[str, Any]]
    kinds: dict[str, dict[str, Any]]
    figure6_system: int
    claims: dict[str, dict[str, Any]]
    figure8: dict[str, Any] | None = None
    #: the claims as a Markdown table (:func:`~neurobody.experiments.claims.claims_table`)
    table: str = ""
    lock_check_periods: float = 0.0
    wall_s: float = 0.0
    visits: list[list[Visit]] | None = unsaved()
    data: dict[str, torch.Tensor] | None = unsaved()
    pooled: dict[str, dict] | None = unsaved()
    landscapes: LandscapeSequences | None = unsaved()
    note: str | None = unsaved()


# -- the exploration run ------------------------------------------------------------------------
def explore(
    config: PaperConfig,
    settings: ExplorationSettings,
    out: Path,
    stepping: Stepping = DEFAULT_STEPPING,
    copies: int = 1,
    resume: bool = False,
    label: str = "",
) -> tuple[Run, dict]:
    """Both kinds of system, ``settings.seeds`` each, as one batch: basic systems first; the run is
    saved in ``out``. Returns it and its timing.

    With ``copies`` > 1 the batch holds that many such blocks of ``2 * seeds`` systems one after
    the other (the same initial phases in each), and ``config``'s per-batch parameters have
    ``copies * 2 * seeds`` entries (a sweep's configurations in one batch); ``run.select`` takes
    one block out for :func:`analyse`. With ``resume`` a complete run of the same length and
    ``label`` (saved in its meta) already in ``out`` is loaded instead of run again, and an
    incomplete one is continued (:func:`~neurobody.experiments.runs.run_batch`)."""
    s = settings
    phases = random_phases(s.seeds, s.seed).repeat(2 * copies, 1)
    learning = torch.tensor([0.0] * s.seeds + [1.0] * s.seeds, dtype=torch.float64).repeat(copies)
    batch = len(learning)
    duration = s.periods * PERIOD
    if resume and (done := reusable(out, duration, label)) is not None:
        return done, {"systems": batch, "steps": done.steps, "reused": str(out)}
    circuit = massspring_circuit(config.with_(learning=learning), initial_phase=phases)
    sim = Simulator(circuit, config.dt, record=RECORD, every=s.every, **stepping.options())
    state = circuit.initial_state(batch)
    start = time.perf_counter()
    # a few steps first, so the compilation is timed apart from the stepping
    sim.run(state, sim.chunk * config.dt, progress=False)
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    if resume:
        run, how = run_batch(sim, state, duration, out, label)
    else:
        run, how = sim.run(state, duration, out_dir=out, meta={"label": label}), "ran"
    wall = time.perf_counter() - start
    timing = {
        "systems": batch,
        "steps": run.steps,
        "compile_s": compile_s,
        "wall_s": wall,
        "system_steps_per_s": batch * run.steps / wall,
        "us_per_batch_step": 1e6 * wall / max(run.steps, 1),
    }
    if how == "resumed":
        timing["resumed"] = str(out)  # the wall time is only the part left
    return run, timing


def _kind_seed(b: int, seeds: int) -> tuple[str, int]:
    return KINDS[b // seeds], b % seeds


def _window(rec, i0: int) -> dict[str, torch.Tensor]:
    """The analysed part of the records (after the warm-up), as plain tensors ``[B, T(, d)]``."""
    return {
        "time": rec["time"][:, i0:],
        "mu": rec["controller", "mu"][:, i0:, 0],
        "E_d": rec["controller", "E_d"][:, i0:, 0],
        "z": rec["controller", "z"][:, i0:, 0],
        "E": rec["performance", "E"][:, i0:, 0],
        "phi": rec["phase", "phi"][:, i0:],
    }


def analyse(
    run: Run, seeds: int, eps: float = EPS_STABLE, confirmed: dict[int, bool] | None = None
) -> tuple[list[dict], list[list[Visit]], dict[str, torch.Tensor]]:
    """Per system (sections 4.3-4.4): its visits to the stable regime (``mu < eps``, those begun
    after the warm-up), visit statistics per region, residence, the highest performance, the reflex
    weights' growth and whether exploration stopped for good: the system entered the stable
    regime for the last time at least :data:`LOCK_PERIODS` before the end (or a tenth of the run)
    and, where :func:`confirm_locks` stepped it on (``confirmed``, by batch index), it never left
    in that check either. Its final stay's E against the aspiration levels is kept, so that a
    stay at the aspiration can be told from one below it.

    Returns the per-system summaries, the visits per system and the analysed records.
    """
    rec = run.records
    i0 = int((rec["time"][0] < WARMUP_PERIODS * PERIOD).sum())
    data = _window(rec, i0)
    sample_dt = float(data["time"][0, 1] - data["time"][0, 0])
    observed = data["time"].shape[1] * sample_dt
    w = rec["plasticity", "w"]
    enters, exits = run.events["controller.enter"], run.events["controller.exit"]
    final = run.state["controller"]
    e_end = run.state["performance", "E"][:, 0]
    summaries, visits = [], []
    for b in range(int(rec.batch_size[0])):
        kind, seed = _kind_seed(b, seeds)
        found = find_visits(data["time"][b], data["mu"][b], data["E"][b], data["phi"][b], eps, system=b)
        vs = [v for v in found if v.start_index > 0]
        visits.append(vs)
        stats = region_statistics(vs, observed)
        res = residence(data["phi"][b], data["mu"][b], data["time"][b], eps)
        t_in, t_out = enters.of(b).time, exits.of(b).time
        last_in, stable_at_end, long_stay = _final_stay(run, b)
        stopped = long_stay and (confirmed is None or confirmed.get(b, True))
        e_d_end = float(final["E_d"][b, 0])
        summaries.append(
            {
                "kind": kind,
                "seed": seed,
                "visits": len(vs),
                "observed_s": observed,
                "regions": {r: _stats_json(stats[r]) for r in REGIONS},
                "residence": {
                    r: {"fraction": res[r].fraction, "stable_fraction": res[r].stable_fraction} for r in REGIONS
                },
                "time_in_A_fraction": res["A"].fraction,
                "stable_time_fraction": float((data["mu"][b] < eps).double().mean()),
                "max_mu": float(data["mu"][b].max()),
                "time_mu_above_0.9_fraction": float((data["mu"][b] > 0.9).double().mean()),
                "max_E": float(data["E"][b].max()),
                "max_E_in_visits": max((v.max_e for v in vs), default=float("nan")),
                "visits_with_max_E_ge_0.9": sum(v.max_e >= 0.9 for v in vs),
                "max_abs_w": float(w[b].abs().max()),
                "final_max_abs_w": float(run.state["plasticity", "w"][b].abs().max()),
                "entries": len(t_in),
                "exits": len(t_out),
                "last_entry_s": last_in,
                "stable_at_end": stable_at_end,
                "final_stay_s": run.t - last_in if stable_at_end else 0.0,
                "final_E": float(e_end[b]),
                "final_E_d": e_d_end,
                "final_E_min": float(final["E_min"][b, 0]) if "E_min" in final.keys() else None,
                "final_stay_at_aspiration": bool(stable_at_end and float(e_end[b]) >= 0.99 * e_d_end),
                "lock_check_left": None if confirmed is None or b not in confirmed else not confirmed[b],
                "stopped_for_good": stopped,
                "locked_fraction_of_run": (run.t - last_in) / run.t if stopped else 0.0,
            }
        )
    return summaries, visits, data


def _final_stay(run: Run, b: int) -> tuple[float | None, bool, bool]:
    """System ``b``'s last entry into the stable regime (``None``: never), whether it is still
    stable at the end, and whether that stay has lasted :data:`LOCK_PERIODS` (or a tenth of the
    run)."""
    t_in, t_out = run.events["controller.enter"].of(b).time, run.events["controller.exit"].of(b).time
    last_in = float(t_in.max()) if len(t_in) else None
    stable_at_end = last_in is not None and (len(t_out) == 0 or float(t_out.max()) < last_in)
    long_stay = stable_at_end and run.t - last_in >= min(LOCK_PERIODS * PERIOD, 0.1 * run.t)
    return last_in, stable_at_end, long_stay


def confirm_locks(
    config: PaperConfig, run: Run, seeds: int, periods: float, stepping: Stepping = DEFAULT_STEPPING
) -> dict[int, bool]:
    """Step the systems that end ``run`` in a stable stay of at least :data:`LOCK_PERIODS` on
    from their final state for ``periods`` CPG periods (one batch, nothing recorded): ``{batch
    index: True}`` for those that never leave the stable regime in that time (a lock for good),
    ``False`` for those that do (a long stay, not a lock)."""
    candidates = [b for b in range(int(run.state.batch_size[0])) if _final_stay(run, b)[2]]
    if not candidates or periods <= 0:
        return {}
    idx = torch.tensor(candidates)
    learning = torch.tensor([float(b >= seeds) for b in candidates], dtype=torch.float64)
    # the phases only set an initial state, which the run's final one replaces
    circuit = massspring_circuit(config.with_(learning=learning), initial_phase=0.0)
    options = {**stepping.options(), "progress": False}
    sim = Simulator(circuit, config.dt, record=["controller.mu"], every=int(options["chunk"]), **options)
    check = sim.run(run.state[idx].clone(), periods * PERIOD, t0=run.t)
    return {int(b): not len(check.events["controller.exit"].of(k).time) for k, b in enumerate(candidates)}


def _stats_json(s) -> dict:
    return {
        "count": s.count,
        "total_duration_s": s.total_duration,
        "mean_duration_s": s.mean_duration,
        "residence_fraction": s.residence_fraction,
    }


def pooled(kind_visits: Sequence[Visit], observed: float) -> dict:
    """The region statistics and performance histogram of all visits of one kind (Figure 7):
    ``stats``, ``histogram`` and their ``json``."""
    stats = region_statistics(kind_visits, observed)
    hist = performance_histograms(kind_visits)
    return {
        "stats": stats,
        "histogram": hist,
        "json": {
            "visits": len(kind_visits),
            "observed_s": observed,
            "regions": {r: _stats_json(stats[r]) for r in REGIONS},
            "histogram": {
                "edges": hist.edges.tolist(),
                "counts": hist.counts.tolist(),
                "durations_s": hist.durations.tolist(),
            },
            "max_E_in_visits": max((v.max_e for v in kind_visits), default=float("nan")),
            "visits_with_max_E_ge_0.9": sum(v.max_e >= 0.9 for v in kind_visits),
        },
    }


def pooled_kinds(visits: list[list[Visit]], data: dict[str, torch.Tensor], seeds: int) -> dict[str, dict]:
    """:func:`pooled` for each kind of system, from :func:`analyse`'s visits and records."""
    observed = data["time"].shape[1] * float(data["time"][0, 1] - data["time"][0, 0])
    return {
        k: pooled([v for b, per in enumerate(visits) if b // seeds == i for v in per], observed * seeds)
        for i, k in enumerate(KINDS)
    }


def judge_run(
    config: PaperConfig, run: Run, seeds: int, lock_check: float, stepping: Stepping = DEFAULT_STEPPING
) -> tuple[list[dict], list[list[Visit]], dict[str, torch.Tensor]]:
    """:func:`analyse` of an exploration run of ``config`` (its stable threshold), its final stays
    checked for ``lock_check`` periods by :func:`confirm_locks`."""
    confirmed = confirm_locks(config, run, seeds, lock_check, stepping)
    return analyse(run, seeds, config.eps_stable, confirmed)


def exploration_claims(systems: list[dict]) -> dict[str, dict]:
    """The mechanism test and claims (d) and (e) of :func:`analyse`'s per-system summaries
    (:mod:`neurobody.experiments.claims`)."""
    return {"mechanism": mechanism_test(systems), "d": claim_d(systems), "e": claim_e(systems)}


def rejudge(folder: Path, lock_check: float = 1000.0, stepping: Stepping = DEFAULT_STEPPING) -> dict[str, Any]:
    """The claims of a finished study in ``folder`` (its ``summary.json`` and ``run/``) recomputed
    with this version's statistics: ``{"configuration", "config", "departures", "periods",
    "seeds", "seed", "systems", "claims"}`` (no Figure 8)."""
    folder = Path(folder)
    saved = json.loads((folder / "summary.json").read_text())
    config = PaperConfig.from_summary(saved["config"])
    run = Run.load(folder / "run")
    systems, _, _ = judge_run(config, run, saved["seeds"], lock_check, stepping)
    return {
        "configuration": saved["configuration"],
        "config": config.summary(),
        "departures": config.departures(),
        "unsourced": config.unsourced(),
        "periods": saved["periods"],
        "seeds": saved["seeds"],
        "seed": saved["seed"],
        "systems": systems,
        "claims": exploration_claims(systems),
    }


# -- Figure 8 -------------------------------------------------------------------------------------
def _figure8_once(config: PaperConfig, settings: ExplorationSettings, seed: int, stepping: Stepping):
    s = settings
    result = landscape_sequences(
        massspring_circuit,
        config,
        starts=[PAPER_CENTERS[0], None],
        rules=["same", "natural"],
        steps=s.fig8_steps,
        grid=s.fig8_grid,
        revolutions=s.fig8_revolutions,
        learn_periods=s.fig8_learn,
        seed=seed,
        simulator=stepping.options(),
    )
    half = s.fig8_revolutions * PERIOD / 2

    def describe(land) -> dict:
        return {
            "region_share": land.region_share(),
            "region_share_late": land.region_share(after=half),
            "converged_runs": int(land.converged().sum()),
            "converged_regions": land.converged_regions(),
            "attractors": land.attractors()[:4],
        }

    home = result.base.weights
    out = {
        "seed": seed,
        "base": describe(result.base),
        "sequences": {
            name: {
                "rule": rule,
                "steps": [
                    {
                        "pattern": st.pattern,
                        "held_phi": st.held_phi,
                        "max_abs_dw_from_homosynaptic": float((st.weights_after - home).abs().max()),
                        "max_abs_dw_this_step": float((st.weights_after - st.weights_before).abs().max()),
                        "weights": st.weights_after.tolist(),
                        **describe(st.landscape),
                    }
                    for st in seq
                ],
            }
            for name, rule, seq in zip(("A", "B"), result.rules, result.sequences, strict=True)
        },
    }
    return result, out


def figure8(
    config: PaperConfig, settings: ExplorationSettings, stepping: Stepping = DEFAULT_STEPPING
) -> tuple[LandscapeSequences, dict]:
    """Section 4.4's landscape deformation, ``settings.fig8_sequences`` times (grid seeds
    ``settings.seed * settings.fig8_sequences + k``): sequence A learns again and again for region
    A's centre held by hand (Figure 8A1-A2), sequence B each time for the pattern the system
    entrained to on the previous landscape (B1-B5), both from the basic landscape S. Returns the
    first seed's sequences (the figure) and every seed's numbers (``runs``, for claim (f))."""
    s = settings
    start = time.perf_counter()
    first, runs = None, []
    for k in range(s.fig8_sequences):
        # grid seeds of different study seeds never overlap: their (f) verdicts are independent
        result, out = _figure8_once(config, s, s.seed * s.fig8_sequences + k, stepping)
        first = first or result
        runs.append(out)
    summary = {
        "grid": s.fig8_grid,
        "revolutions": s.fig8_revolutions,
        "learn_periods": s.fig8_learn,
        "steps": s.fig8_steps,
        "sequences": s.fig8_sequences,
        "wall_s": time.perf_counter() - start,
        "runs": runs,
    }
    return first, summary


# -- the study ------------------------------------------------------------------------------------
def write_visits(visits: list[list[Visit]], seeds: int, path: Path) -> None:
    """Every visit, one row each (CSV)."""
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["kind", "seed", "start_s", "duration_s", "region", "max_E", "mean_E", "phi12", "phi13", "open"])
        for b, per in enumerate(visits):
            kind, seed = _kind_seed(b, seeds)
            for v in per:
                out.writerow(
                    [kind, seed, f"{v.start:.2f}", f"{v.duration:.2f}", v.region, f"{v.max_e:.4f}", f"{v.mean_e:.4f}"]
                    + [f"{v.phi[0]:.4f}", f"{v.phi[1]:.4f}", v.open]
                )


def exploration_study(
    config: PaperConfig,
    out: Path,
    settings: ExplorationSettings = ExplorationSettings(),
    stepping: Stepping = DEFAULT_STEPPING,
    configuration: str = "working",
) -> ExplorationStudy:
    """The exploration of ``config`` (the run saved in ``out / "run"``, every visit in
    ``out / "visits.csv"``), its statistics, the mechanism's test, the claims (d) and (e), and with
    ``settings.figure8`` Figure 8 and claim (f). ``configuration`` names ``config`` in the result."""
    s, out = settings, Path(out)
    start = time.perf_counter()
    run, timing = explore(config, s, out / "run", stepping)
    systems, visits, data = judge_run(config, run, s.seeds, s.lock_check, stepping)
    kinds = pooled_kinds(visits, data, s.seeds)
    write_visits(visits, s.seeds, out / "visits.csv")
    study = ExplorationStudy(
        configuration=configuration,
        config=config.summary(),
        departures=config.departures(),
        periods=s.periods,
        seeds=s.seeds,
        seed=s.seed,
        every=s.every,
        warmup_periods=WARMUP_PERIODS,
        initial_phases=random_phases(s.seeds, s.seed).tolist(),
        lock_check_periods=s.lock_check,
        exploration=timing,
        systems=systems,
        kinds={k: v["json"] for k, v in kinds.items()},
        figure6_system=s.epoch_system if s.epoch_system is not None else int(np.argmax([len(v) for v in visits])),
        claims=exploration_claims(systems),
        visits=visits,
        data=data,
        pooled=kinds,
        note=config.departure_note(),
    )
    if s.figure8:
        study.landscapes, study.figure8 = figure8(config, s, stepping)
        study.claims["f"] = claim_f(study.figure8["runs"])
    study.table = claims_table(study.claims)
    study.wall_s = time.perf_counter() - start
    return study


# -- figures 6-9 ----------------------------------------------------------------------------------
def _thin(points: np.ndarray, values: np.ndarray, most: int = 60000) -> tuple[np.ndarray, np.ndarray]:
    """At most ``most`` evenly spaced points, so the scatter plots stay light."""
    step = max(1, len(points) // most)
    return points[::step], values[::step]


def _plot_epochs(study: ExplorationStudy, path: Path) -> None:
    """Figure 6: a window around the first three visits of one system (at most 400 periods)."""
    b, data = study.figure6_system, study.data
    t = data["time"][b]
    vs = study.visits[b][:3]
    margin, longest = 4 * PERIOD, 400 * PERIOD
    t0 = max(float(t[0]), vs[0].start - margin) if vs else float(t[0])
    t1 = min(float(t[-1]), (vs[-1].end + margin) if vs else t0 + longest, t0 + longest)
    sel = (t >= t0) & (t <= t1)
    kind, seed = _kind_seed(b, study.seeds)
    plot_epoch_time_course(
        t[sel].numpy(),
        data["mu"][b][sel].numpy(),
        data["E"][b][sel].numpy(),
        data["E_d"][b][sel].numpy(),
        data["z"][b][sel].numpy(),
        data["phi"][b][sel].numpy(),
        path,
        eps=study.config["eps_stable"],
        title=f"Figure 6: epochs of chaotic search, {kind} system, seed {seed}\n{study.note or ''}",
    )


def _plot_maps(study: ExplorationStudy, kind: str, out: Path) -> None:
    """Figures 7A/D and 9 for one kind of system (all its seeds pooled)."""
    k, seeds, data = KINDS.index(kind), study.seeds, study.data
    rows = slice(k * seeds, (k + 1) * seeds)
    pts, vals = stable_points(data["phi"][rows], data["mu"][rows], data["E"][rows], study.config["eps_stable"])
    pts, vals = _thin(pts.numpy(), vals.numpy())
    vs = [v for per in study.visits[rows] for v in per]
    # the square maps are narrower than the other figures: their title wraps shorter
    note = textwrap.fill((study.note or "").replace("\n", " "), 72)
    tag = f"{kind} system, {seeds} seed(s) x {study.periods:g} periods\n{note}"
    plot_visits_map(pts, out / f"fig7_{kind}_points.png", colour_by="region", title=f"Figure 7: stable points, {tag}")
    plot_visits_map(
        pts, out / f"fig9_{kind}_points.png", values=vals, title=f"Figure 9: stable points by performance, {tag}"
    )
    plot_visits_map(vs, out / f"fig9_{kind}_maxima.png", title=f"Figure 9: the maximum of each visit, {tag}")
    plot_visits_map(
        pts,
        out / f"fig9_{kind}_zoom.png",
        values=vals,
        maxima=vs,
        extent=(-math.pi, 0.0, -math.pi, 0.0),
        title=f"Figure 9: 3rd quadrant (region A), {tag}",
    )


def plot_exploration_figures(study: ExplorationStudy, out: Path) -> None:
    """Figures 6-9 of an :func:`exploration_study` computed in this process, into ``out``:

    * ``fig6_epochs.png``: mu, E and E_d, z and the phases around a few visits of one system;
    * ``fig7_{basic,learning}_points.png`` (the points visited in the stable regime, coloured by
      region), ``fig7_region_bars.png`` (visit duration and count per region),
      ``fig7_performance_histograms.png`` (visits per bin of their highest performance);
    * ``fig9_{basic,learning}_points.png`` (visited points coloured by performance),
      ``fig9_{basic,learning}_maxima.png`` (the highest point of each visit) and
      ``fig9_{basic,learning}_zoom.png`` (the 3rd quadrant, region A, magnified);
    * ``fig8_landscapes.png`` (when the study ran Figure 8): one row per sequence, the basic
      landscape S first."""
    if study.data is None:
        raise ValueError("a loaded ExplorationStudy holds no records: plot one computed in this process")
    out = Path(out)
    _plot_epochs(study, out / "fig6_epochs.png")
    for kind in KINDS:
        _plot_maps(study, kind, out)
    tag = f"{study.seeds} seed(s) x {study.periods:g} periods per kind\n{study.note or ''}"
    basic, learning = study.pooled["basic"], study.pooled["learning"]
    plot_region_bars(basic["stats"], learning["stats"], out / "fig7_region_bars.png", title=tag)
    plot_performance_histograms(
        basic["histogram"], learning["histogram"], out / "fig7_performance_histograms.png", title=tag
    )
    if study.landscapes is not None:
        f8 = study.figure8
        plot_landscape_sequences(
            study.landscapes,
            out / "fig8_landscapes.png",
            f"Figure 8: {f8['grid']}x{f8['grid']} grid, {f8['revolutions']:g} revolutions,"
            f" learning {f8['learn_periods']:g} periods per step; A: for region A's centre, B: natural patterns",
        )
