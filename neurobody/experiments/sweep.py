"""A sweep over the paper's ambiguous choices on the mass-spring system.

Each named configuration in :data:`CONFIGURATIONS` is one reading of the paper
(:class:`~neurobody.architectures.PaperConfig` fields; the geometry is the body's pre-stretch).
For each, the sweep reports:

1. *the basic landscape* (Figure 4's procedure, :mod:`neurobody.experiments.landscape`): a grid of
   initial phases and one run from the in-phase point (0, 0) (each moved by a small random
   deviation), at mu = 0 with learning off; the clusters of the converged end points (the
   attractors), how many runs end near (0, 0) and whether the run started there stays (the
   in-phase state is stable), the mass's radius at the end;
2. *the wander at maximal chaoticity*: a few runs from random phases with mu held at 1 (z =
   0.41, Figure 3's right end): the mean phase change per revolution of CPG 1 and the fraction
   of the torus cells the Poincare points visit, after a transient, and how many runs still
   move at the end (their phase change over the last revolutions above :data:`WANDERING_STEP`);
3. with ``explore``, *the exploration statistics* of a short exploration of the basic and the
   learning system (:mod:`neurobody.experiments.exploration`): visits per region, residence in
   A, the highest performance, the reflex weights' growth, the claims (d) and (e).

Batches: configurations that differ only in numbers the circuit takes per system
(:data:`BATCHED`) run in one batch, with those numbers as per-system tensors; the readings that are
strings (eq 6's amplitude, the phase definition, eq 10, eq 11's target) need a circuit, hence a
compile, each. Stages 1 and 2 are one run per circuit (the grid at mu = 0 and the wander runs at
mu = 1 side by side); with mu held there is no controller and with learning off no plasticity,
so eq (10), E_d's start and eq (11)'s target do not enter them, and configurations differing
only there share those runs (``landscape_runs_shared_by``).
"""

from __future__ import annotations

import json
import logging
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, TypeVar

import torch

from ..analysis import REGIONS, Landscape, phase_grid, phase_wander, random_phases
from ..analysis.lock import NoWavesError, lock_analysis
from ..architectures import PaperConfig
from ..blocks.bifurcation import z_of_mu
from ..blocks.constants import PERIOD
from ..blocks.motor import homosynaptic_weights
from ..recording import Run
from ..simulator import Simulator
from .claims import claim_d, claim_e, mechanism_test
from .exploration import ExplorationSettings, analyse, explore, pooled_kinds
from .landscape import LandscapeDescription, describe_landscape, mass_radius, plot_grid_landscape
from .massspring import massspring_circuit
from .parallel import Workers, map_batches
from .results import Result, strict_json, unsaved
from .runs import DEFAULT_STEPPING, Stepping, run_batch

logger = logging.getLogger(__name__)
T = TypeVar("T")

__all__ = [
    "BATCHED",
    "CONFIGURATIONS",
    "UNUSED_WITH_MU_HELD",
    "WANDERING_STEP",
    "SweepJob",
    "SweepLandscape",
    "SweepResult",
    "SweepSettings",
    "batch_config",
    "batches",
    "configuration_names",
    "explorations",
    "landscapes_and_wander",
    "plot_sweep_figures",
    "sweep",
    "write_configuration_summaries",
    "write_table",
    "with_mu_held",
]

WORKING = PaperConfig()
#: the readings swept: name -> (what it changes, the configuration)
CONFIGURATIONS: dict[str, tuple[str, PaperConfig]] = {
    "default": ("the working configuration: pre-stretch 2, -Ib, RMS eq (6), eq (10) as the text", WORKING),
    "printed": ("the model as printed: pre-stretch 1, +Ib, |.| in eq (6), eq (10)'s Heaviside", PaperConfig.printed()),
    "plus_ib": ("+Ib as printed in eq (4), pre-stretch 2", WORKING.with_(ib_sign=1.0)),
    "prestretch_1.5": ("anchors at 1.5 rest lengths", WORKING.with_(prestretch=1.5)),
    "prestretch_2.5": ("anchors at 2.5 rest lengths", WORKING.with_(prestretch=2.5)),
    "prestretch_3": ("anchors at 3 rest lengths", WORKING.with_(prestretch=3.0)),
    "abs_amplitude": ("eq (6) as printed, |I - Ibar|, with -Ib", WORKING.with_(amplitude="abs")),
    "ed_printed": ("eq (10)'s printed Heaviside (E_d falls fast, rises slowly)", WORKING.with_(ed_rule="printed")),
    "timing_phase": ("phases from interpolated zero-crossing times", WORKING.with_(phase_definition="timing")),
    "phase_offset_0": ("the angle read-out without the offset pi", WORKING.with_(phase_offset=0.0)),
    "reference_equilibrium": ("S^II relative to the equilibrium length 2", WORKING.with_(reference_length=2.0)),
    "sensors_equilibrium": (
        "S^Ia and S^II relative to and scaled by the equilibrium length 2",
        WORKING.with_(reference_length=2.0, scale_length=2.0),
    ),
    "target_drive": ("eq (11)'s error relative to the CPG drive x^cpg", WORKING.with_(learning_target="drive")),
    "narrow_landscape": (
        "eq (20) with 2 sigma^2 = 0.4 (the caption's 'variance 0.4' as the exponent's denominator)",
        WORKING.with_(variance=0.2),
    ),
    "exploring": (
        "the exploring preset: epsilon 0.044, g 0.6, c 0.5, weights bounded, B and C moved (for sigma^2 0.5) from"
        " the waves, E_d falling 25x slower",
        PaperConfig.exploring(),
    ),
}
#: the PaperConfig fields the circuit takes per system (per-batch tensors [B]) in a sweep batch
BATCHED = ("ib_sign", "phase_offset", "prestretch", "spindle_weight", "g", "reference_length", "scale_length")
#: the fields that do not enter a run with mu held and learning off (no controller, no performance
#: measure, no plasticity)
UNUSED_WITH_MU_HELD = (
    "ed_rule",
    "ed_ratio",
    "initial_ed",
    "ed_floor",
    "learning_target",
    "performance",
    "centers",
    "heights",
    "variance",
    "speed_scale",
)
#: a run still wanders at the end when its phase change per revolution there exceeds this (rad)
WANDERING_STEP = 0.1
#: the batches one after the other in this process
LOCAL = Workers(backend="local")


def configuration_names(text: str) -> tuple[str, ...]:
    """The configurations of a comma-separated list of names (``"all"``: every one of
    :data:`CONFIGURATIONS`); :class:`SweepSettings` refuses an unknown one."""
    return tuple(CONFIGURATIONS) if text == "all" else tuple(n.strip() for n in text.split(","))


@dataclass(frozen=True)
class SweepSettings:
    """What the sweep runs.

    Attributes:
        names: the configurations (keys of :data:`CONFIGURATIONS`), in the order reported.
        dt: the step of every configuration (the printed model's own is 0.001).
        seed: seed of the grid's deviations and the random phases.
        grid: grid points per axis (the paper: 20).
        xi: std of the random deviation of each grid point (rad).
        revolutions: run length of stages 1-2 in CPG periods (the paper: > 300).
        wander_runs: initial conditions of the wander runs.
        wander_mu: the mu of the wander runs (1: z = 0.41).
        wander_after: the transient left out, in revolutions.
        late: the revolutions at the end that tell if a run still moves.
        bins: torus cells per axis for the cells visited.
        every: sample the mass position every this many steps.
        explore: also run a short exploration of each configuration (stage 3).
        explore_periods, explore_seeds, explore_every: its length in periods, systems of each
            kind, and sampling.
        lock: also run the lock analysis of each configuration (:mod:`neurobody.analysis.lock`):
            its two waves, their performance, the mu at which each is left and the E_d needed to
            leave it, so that the table shows which readings can keep exploring at all.
        lock_runs, lock_revolutions: its runs per wave and mu, and their length in periods.
    """

    names: tuple[str, ...] = tuple(CONFIGURATIONS)
    dt: float = WORKING.dt
    seed: int = 0
    grid: int = 6
    xi: float = 0.01
    revolutions: float = 120
    wander_runs: int = 4
    wander_mu: float = 1.0
    wander_after: float = 20
    late: float = 10
    bins: int = 10
    every: int = 50
    explore: bool = False
    explore_periods: float = 200
    explore_seeds: int = 2
    explore_every: int = 20
    lock: bool = False
    lock_runs: int = 2
    lock_revolutions: float = 60

    def __post_init__(self) -> None:
        unknown = [n for n in self.names if n not in CONFIGURATIONS]
        if unknown:
            raise ValueError(f"unknown configuration(s) {', '.join(unknown)}; choose from {', '.join(CONFIGURATIONS)}")
        if self.grid < 1 or self.wander_runs < 1 or self.bins < 1 or self.every < 1:
            raise ValueError("grid, wander_runs, bins and every must be >= 1")
        if not 0 <= self.wander_after < self.revolutions or not 0 < self.late <= self.revolutions:
            raise ValueError("need 0 <= wander_after < revolutions and 0 < late <= revolutions")


@dataclass(kw_only=True)
class SweepLandscape(LandscapeDescription):
    """Stage 1 of one configuration: its basic landscape on the sweep's grid."""

    grid: int
    revolutions: float


@dataclass
class SweepResult(Result):
    """The sweep's result (``sweep_summary.json``): its settings, the batches it ran, and per
    configuration its description, configuration, landscape, wander and (with ``explore``)
    exploration. ``landscapes`` (not saved) holds each configuration's grid and wander
    :class:`~neurobody.analysis.Landscape` for the figures."""

    settings: dict[str, Any]
    batches: list[dict[str, Any]]
    wall_s: float
    configurations: dict[str, dict[str, Any]]
    landscapes: dict[str, tuple[Landscape, Landscape]] | None = unsaved()


# -- batches ----------------------------------------------------------------------------------------
def _key(config: PaperConfig, leave_out: Sequence[str] = ()) -> str:
    fields = {k: v for k, v in config.summary().items() if k not in leave_out}
    return json.dumps(fields, sort_keys=True, default=str)


def batches(configs: dict[str, PaperConfig]) -> list[list[list[str]]]:
    """The configurations grouped into batches: each batch holds the configurations equal in all
    but the :data:`BATCHED` fields (one circuit), as units of names whose configurations are equal
    in every field (one set of runs). Batches, units and names keep the order given."""
    groups: dict[str, dict[str, list[str]]] = {}
    for name, config in configs.items():
        units = groups.setdefault(_key(config, BATCHED), {})
        units.setdefault(_key(config), []).append(name)
    return [list(units.values()) for units in groups.values()]


def batch_config(configs: Sequence[PaperConfig], per_unit: int, **changes) -> PaperConfig:
    """One circuit's configuration for units of ``per_unit`` systems each, one unit per
    configuration in ``configs`` (equal in all but the :data:`BATCHED` fields), those fields as
    per-system tensors; ``changes`` on top."""
    per_system = {
        f: torch.tensor([float(getattr(c, f)) for c in configs], dtype=torch.float64).repeat_interleave(per_unit)
        for f in BATCHED
    }
    return configs[0].with_(**per_system, **changes)


def with_mu_held(config: PaperConfig) -> PaperConfig:
    """``config`` as a run with mu held and learning off sees it (:data:`UNUSED_WITH_MU_HELD` at
    their defaults), so that configurations differing only there share those runs."""
    return config.with_(**{f: getattr(WORKING, f) for f in UNUSED_WITH_MU_HELD})


# -- stages 1 and 2 -------------------------------------------------------------------------------
def _wander_statistics(settings: SweepSettings, run: Run, eps_stable: float) -> dict:
    """How much the phases of the wander runs ``run`` (all at mu = ``wander_mu``) wander: the
    phase change per revolution and the torus cells visited after the transient, and the phase
    change over the last ``late`` revolutions (is the run still moving at the end?)."""
    s = settings
    ev = run.events["phase.phase"]
    n = int(run.records.batch_size[0])
    step, cells = phase_wander(ev.batch, ev.time, ev.values, n, s.wander_after * PERIOD, s.bins)
    late, _ = phase_wander(ev.batch, ev.time, ev.values, n, run.t - s.late * PERIOD, s.bins)
    return {
        "mu": s.wander_mu,
        "z": float(z_of_mu(torch.tensor(s.wander_mu), eps_stable)),
        "runs": n,
        "after_revolutions": s.wander_after,
        "bins": s.bins,
        "mean_phase_step_rad": float(step.nanmean()),
        "cells_visited_fraction": float(cells.mean()),
        "phase_step_per_run": step.tolist(),
        "cells_visited_per_run": cells.tolist(),
        "late_revolutions": s.late,
        "late_phase_step_per_run": late.tolist(),
        "runs_wandering_at_end": int((late > WANDERING_STEP).sum()),
        "final_mass_radius_mean": float(mass_radius(run).mean()),
    }


@dataclass(frozen=True)
class SweepJob:
    """What every stage of a sweep works from: the settings, the configurations by name, the
    study's folder (runs in ``out / "runs"``), the neural stepping and the workers whose tasks run
    the batches (plain data: it travels to each task)."""

    settings: SweepSettings
    configs: dict[str, PaperConfig]
    out: Path
    stepping: Stepping = DEFAULT_STEPPING
    workers: Workers = LOCAL

    def each_batch(self, stage: Callable[[SweepJob, int, list[list[str]]], T]) -> list[T]:
        """``stage(self, i, units)`` for every batch ``i`` of :func:`batches` of the
        configurations, each a task of the workers, in order."""
        return map_batches(stage, [(self, i, units) for i, units in enumerate(batches(self.configs))], self.workers)


def _landscape_batch(job: SweepJob, i: int, units: list[list[str]]) -> tuple[dict, dict, dict]:
    """Stages 1-2 of one batch (``job.configs``: as runs with mu held see them): one run in
    ``out / "runs" / f"landscape_{i}"`` holding, per unit, the grid's systems (mu = 0) then the
    wander runs. Returns the results and landscapes per name and the batch's description."""
    s, held = job.settings, job.configs
    # the grid, and one run from the in-phase point (up to the grid's deviation) that tells if it is stable
    grid_phases = torch.cat([phase_grid(s.grid, s.xi, s.seed), phase_grid(1, s.xi, s.seed + 2)])
    wander_phases = random_phases(s.wander_runs, s.seed + 1)
    n_grid, per_unit = len(grid_phases), len(grid_phases) + len(wander_phases)
    duration = s.revolutions * PERIOD
    weights = homosynaptic_weights(3)
    mu = torch.zeros(per_unit, dtype=torch.float64)
    mu[n_grid:] = s.wander_mu
    config = batch_config([held[u[0]] for u in units], per_unit, fixed_mu=mu.repeat(len(units)), learning=0.0)
    phases = torch.cat([grid_phases, wander_phases]).repeat(len(units), 1)
    circuit = massspring_circuit(config, initial_phase=phases)
    sim = Simulator(circuit, s.dt, record=["body.com_pos"], every=s.every, **job.stepping.options())
    logger.info(f"landscape batch {i}: {', '.join('='.join(u) for u in units)} ({len(phases)} systems)")
    start = time.perf_counter()
    folder, label = Path(job.out) / "runs" / f"landscape_{i}", f"landscape {units}"
    # always reused or resumed where found: the folder holds only this batch's run, and a task
    # run again (its worker died, its node was lost, the driver was killed) finishes its first attempt
    run, how = run_batch(sim, circuit.initial_state(len(phases)), duration, folder, label)
    described = {"stage": "landscape", "units": units, "systems": len(phases), "wall_s": time.perf_counter() - start}
    if how != "ran":
        described[how] = str(folder)
    results, landscapes = {}, {}
    for u, names in enumerate(units):
        grid = run.select(u * per_unit, u * per_unit + n_grid)
        wander = run.select(u * per_unit + n_grid, (u + 1) * per_unit)
        land = Landscape.from_events(grid.events["phase.phase"], grid_phases[:, 1:3], weights, duration)
        wander_land = Landscape.from_events(wander.events["phase.phase"], wander_phases[:, 1:3], weights, duration)
        landscape = SweepLandscape(
            grid=s.grid, revolutions=s.revolutions, **describe_landscape(land, mass_radius(grid))
        )
        result = {
            "landscape": landscape.to_json(),
            "wander": _wander_statistics(s, wander, config.eps_stable),
            "landscape_batch": i,
            "landscape_runs_shared_by": names,
        }
        for name in names:
            results[name] = result
            landscapes[name] = (land, wander_land)
    return results, described, landscapes


def landscapes_and_wander(job: SweepJob) -> tuple[dict, list, dict[str, tuple[Landscape, Landscape]]]:
    """The basic landscape and the wander at mu = ``wander_mu`` of every configuration: per batch
    one run (saved in ``out / "runs"``, a task of the workers) holding, per unit, the grid's
    systems (mu = 0) then the wander runs. A complete run of a batch already there is reused, an
    incomplete one finished (:func:`~neurobody.experiments.runs.run_batch`).

    Returns the results per configuration name, a description of each batch, and the grid's and
    the wander runs' landscapes per name."""
    held = replace(job, configs={n: with_mu_held(c) for n, c in job.configs.items()})
    results, described, landscapes = {}, [], {}
    for r, d, lands in held.each_batch(_landscape_batch):
        results.update(r)
        described.append(d)
        landscapes.update(lands)
    return results, described, landscapes


# -- stage 3 ----------------------------------------------------------------------------------------
def _exploration_batch(job: SweepJob, i: int, units: list[list[str]]) -> tuple[dict, dict]:
    """Stage 3 of one batch: one exploration run in ``out / "runs" / f"explore_{i}" / "run"``, one
    block of systems per unit. Returns the results per name and the batch's description."""
    s, configs = job.settings, job.configs
    ex = ExplorationSettings(
        periods=s.explore_periods, seeds=s.explore_seeds, seed=s.seed, every=s.explore_every, figure8=False
    )
    per_unit = 2 * ex.seeds
    config = batch_config([configs[u[0]] for u in units], per_unit)
    logger.info(f"exploration batch {i}: {', '.join('='.join(u) for u in units)} ({per_unit * len(units)} systems)")
    folder = Path(job.out) / "runs" / f"explore_{i}" / "run"
    # resume=True whatever the sweep's: a task run again finishes what its first attempt saved
    run, timing = explore(config, ex, folder, job.stepping, copies=len(units), resume=True, label=f"explore {units}")
    results = {}
    for u, names in enumerate(units):
        unit = configs[names[0]]
        systems, visits, data = analyse(run.select(u * per_unit, (u + 1) * per_unit), ex.seeds, unit.eps_stable)
        kinds = pooled_kinds(visits, data, ex.seeds)
        result = {
            "periods": ex.periods,
            "seeds": ex.seeds,
            "kinds": {k: v["json"] for k, v in kinds.items()},
            "systems": systems,
            "claims": {"mechanism": mechanism_test(systems), "d": claim_d(systems), "e": claim_e(systems)},
            "explore_batch": i,
            "runs_shared_by": names,
        }
        results.update(dict.fromkeys(names, result))
    return results, {"stage": "explore", "units": units, **timing}


def explorations(job: SweepJob) -> tuple[dict, list]:
    """A short exploration of the basic and the learning system for every configuration
    (:func:`~neurobody.experiments.exploration.explore`, one run per batch saved in
    ``out / "runs"``, a task of the workers), with its statistics and claims (d) and (e).
    Returns the results per name and the batches."""
    results, described = {}, []
    for r, d in job.each_batch(_exploration_batch):
        results.update(r)
        described.append(d)
    return results, described


def sweep(
    settings: SweepSettings,
    out: Path,
    stepping: Stepping = DEFAULT_STEPPING,
    resume: bool = False,
    workers: Workers = LOCAL,
) -> SweepResult:
    """Every stage for the configurations ``settings.names``, their runs saved in ``out / "runs"``,
    each batch a task of ``workers`` (Ray tasks or this process). A batch's complete run already
    there is reused and an incomplete one finished, so a task run again (its worker killed, its
    node lost) or a sweep run again in its folder (``resume``, recorded in the settings: its
    driver was killed) recomputes no finished batch."""
    configs = {name: CONFIGURATIONS[name][1].with_(dt=settings.dt) for name in settings.names}
    job = SweepJob(settings, configs, out, stepping, workers)
    start = time.perf_counter()
    results, described, landscapes = landscapes_and_wander(job)
    if settings.lock:
        for name, config in configs.items():
            results[name] = {**results[name], "lock": lock_of(settings, config, stepping)}
    if settings.explore:
        explored, more = explorations(job)
        described += more
        for name in configs:
            results[name] = {**results[name], "explore": explored[name]}
    results = {
        name: {"description": CONFIGURATIONS[name][0], "config": configs[name].summary(), **results[name]}
        for name in configs
    }
    return SweepResult(
        settings={**asdict(settings), "stepping": asdict(stepping), "resume": resume},
        batches=described,
        wall_s=time.perf_counter() - start,
        configurations=results,
        landscapes=landscapes,
    )


def lock_of(settings: SweepSettings, config: PaperConfig, stepping: Stepping = DEFAULT_STEPPING) -> list[dict]:
    """The lock analysis of one configuration (its waves from a 4 x 4 landscape), as JSON rows;
    a configuration whose landscape has fewer than two converged waves gets an empty list."""
    options = {**stepping.options(), "progress": False}
    try:
        rows = lock_analysis(
            massspring_circuit,
            config,
            runs=settings.lock_runs,
            revolutions=settings.lock_revolutions,
            seed=settings.seed,
            simulator=options,
        )
    except NoWavesError:  # no two converged waves (e.g. the printed model, where nothing moves)
        return []
    return [r.to_json() for r in rows]


# -- outputs ----------------------------------------------------------------------------------------
def write_configuration_summaries(result: SweepResult, out: Path) -> None:
    """Each configuration's ``out / name / summary.json``."""
    for name, r in result.configurations.items():
        (Path(out) / name).mkdir(parents=True, exist_ok=True)
        (Path(out) / name / "summary.json").write_text(json.dumps(strict_json(r), indent=1, default=float))


def plot_sweep_figures(result: SweepResult, out: Path) -> None:
    """Each configuration's ``landscape.png`` (the grid's Poincare points and their density) and
    ``wander.png`` (the same for the wander runs) in ``out / name``."""
    if result.landscapes is None:
        raise ValueError("a loaded SweepResult holds no landscapes: plot one computed in this process")
    s = {k: v for k, v in result.settings.items() if k not in ("stepping", "resume")}
    tag = f"{s['revolutions']:g} revolutions, dt={s['dt']:g}"
    for name, (land, wander) in result.landscapes.items():
        (Path(out) / name).mkdir(parents=True, exist_ok=True)
        title = f"{name}: {s['grid']}x{s['grid']} grid and (0, 0), mu = 0, {tag}"
        plot_grid_landscape(land, Path(out) / name / "landscape.png", title)
        title = f"{name}: {s['wander_runs']} runs at mu = {s['wander_mu']:g}, {tag}"
        plot_grid_landscape(wander, Path(out) / name / "wander.png", title)


def _fmt(x: float | None, spec: str = ".2f") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def _table_row(name: str, result: dict) -> str:
    """One configuration's row of the table."""
    land, wander = result["landscape"], result["wander"]
    clusters = land["clusters"]
    attractors = "; ".join(f"({c['center'][0]:+.2f}, {c['center'][1]:+.2f}) x{c['count']}" for c in clusters[:2])
    if len(clusters) > 2:
        attractors += f"; +{len(clusters) - 2} smaller"
    cells = [
        name,
        attractors or "none",
        f"{land['converged_runs']}/{land['systems']}",
        f"{land['in_phase_runs']}",
        {True: "yes", False: "no", None: "-"}[land["in_phase_stable"]],
        _fmt(land["mean_phase_drift_rad"]),
        _fmt(land["final_mass_radius_mean"]),
        _fmt(wander["mean_phase_step_rad"]),
        _fmt(100 * wander["cells_visited_fraction"], ".0f"),
        f"{wander['runs_wandering_at_end']}/{wander['runs']}",
    ]
    if "lock" in result:
        waves = result["lock"]
        cells += [
            " / ".join(_fmt(w["performance"]) for w in waves) or "-",
            " / ".join(_fmt(w["mu_c"], "g") for w in waves) or "-",
            " / ".join(_fmt(w["ed_needed"]) for w in waves) or "-",
        ]
    if "explore" in result:
        systems = result["explore"]["systems"]
        basic = [x for x in systems if x["kind"] == "basic"]
        learning = [x for x in systems if x["kind"] == "learning"]
        cells += [
            "/".join(str(sum(x["regions"][r]["count"] for x in basic)) for r in REGIONS),
            f"{sum(x['stopped_for_good'] for x in basic)}/{result['explore']['seeds']}",
            _fmt(sum(x["time_in_A_fraction"] for x in learning) / len(learning)),
            f"{_fmt(max(x['max_E'] for x in basic))} / {_fmt(max(x['max_E'] for x in learning))}",
            _fmt(max(x["max_abs_w"] for x in learning), ".1f"),
        ]
    return "| " + " | ".join(cells) + " |"


def write_table(result: SweepResult, path: Path) -> str:
    """``sweep_table.md``: the settings, a legend and one row per configuration; returns the text."""
    s = result.settings
    head = [
        "configuration",
        "attractors (runs)",
        "converged",
        "end near (0,0)",
        "in-phase stable",
        "drift (rad)",
        "mass radius",
        f"step at mu={s['wander_mu']:g} (rad/rev)",
        f"cells visited (% of {s['bins']}x{s['bins']})",
        "still moving",
    ]
    if s.get("lock"):
        head += ["P at the waves", "mu_c", "E_d needed to leave"]
    if s["explore"]:
        head += ["basic visits A/B/C/D", "basic locked", "learning: time in A", "max E basic / learning", "max abs w"]
    lines = [
        f"# Sweep: {s['grid']}x{s['grid']} grid and an in-phase run at mu = 0,"
        f" {s['wander_runs']} runs at mu = {s['wander_mu']:g},"
        f" {s['revolutions']:g} revolutions, dt = {s['dt']:g}"
        + (
            f"; exploration {s['explore_seeds']} seeds x {s['explore_periods']:g} periods per kind"
            if s["explore"]
            else ""
        ),
        "",
        "Attractors: the largest clusters of the converged grid end points (centre (phi_12, phi_13), runs)."
        " In-phase stable: the run started at (0, 0) ends there (also when nothing moves: see the drift, the"
        " mean distance of the grid's end points from their starts). Step and cells: the wander runs' mean"
        " phase change per revolution and the torus cells their Poincare points visit after"
        f" {s['wander_after']:g} revolutions; still moving:"
        f" runs whose step over the last {s['late']:g} revolutions exceeds {WANDERING_STEP:g} rad."
        + (
            " Lock analysis (per wave): P, the smallest mu from which on the wave is left, and the E_d a"
            " system on it needs to leave (P / G^-1(mu_c)); above 1, the map's highest value, it never leaves."
            if s.get("lock")
            else ""
        ),
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    lines += [_table_row(name, r) for name, r in result.configurations.items()]
    text = "\n".join(lines) + "\n"
    Path(path).write_text(text)
    return text
