"""A sweep over the paper's ambiguous choices on the mass-spring system (issue 3, deliverable 3).

Each named configuration below is one reading of the paper (:class:`PaperConfig` fields; the
geometry is the body's pre-stretch). For each, the sweep reports:

1. *the basic landscape* (Figure 4's procedure, :mod:`massspring_landscape`): a grid of initial
   phases and one run from the in-phase point (0, 0) (each moved by a small random deviation), at
   mu = 0 with learning off; the clusters of the converged end points (the attractors), how many
   runs end near (0, 0) and whether the run started there stays (the in-phase state is stable),
   the mass's radius at the end;
2. *the wander at maximal chaoticity*: a few runs from random phases with mu held at 1 (z =
   0.41, Figure 3's right end): the mean phase change per revolution of CPG 1 and the fraction
   of the torus cells the Poincare points visit, after a transient, and how many runs still
   move at the end (their phase change over the last revolutions above 0.1 rad);
3. with ``--explore``, *the exploration statistics* of a short exploration of the basic and the
   learning system (:mod:`massspring_explore`): visits per region, residence in A, the highest
   performance, the reflex weights' growth, the claims (d) and (e).

Batches: configurations that differ only in numbers the circuit takes per system (the pre-stretch,
the Ib sign, the phase offset, the spindle weight, g, the sensor lengths: ``BATCHED``) run in one
batch, with those numbers as per-system tensors; the readings that are strings (eq 6's amplitude,
the phase definition, eq 10, eq 11's target) need a circuit, hence a compile, each. Stages 1 and 2
are one run per circuit (the grid at mu = 0 and the wander runs at mu = 1 side by side); with mu
held there is no controller and with learning off no plasticity, so eq (10), E_d's start and eq
(11)'s target do not enter them, and configurations differing only there share those runs
(``landscape_runs_shared_by``). Every configuration runs at the sweep's ``--dt`` (0.01 by default,
the printed model too, whose own is 0.001; an earlier screen found the same landscapes at dt =
0.001, 0.01 and 0.02).

The default (all 13 configurations, stages 1-2) is three compiled runs of 97,000 steps, one of 8
configurations x 41 systems: estimated at 6-8 minutes on this busy 2-core machine (measured: about
a minute to compile each circuit; 0.32 and 0.42 ms per step for 41 and 82 systems). ``--explore``
adds one compiled run per circuit of the full configurations (6 for the full list).

Writes to ``--out``: one folder per configuration (``summary.json``, ``landscape.png``: the grid's
Poincare points and their density; ``wander.png``: the same for the mu = 1 runs), ``runs/`` (the
batches' logs), ``sweep_summary.json`` and ``sweep_table.md`` (one row per configuration).

    python recipes/massspring_sweep.py                              # small default, 6-8 minutes
    python recipes/massspring_sweep.py --configs default,printed,plus_ib
    python recipes/massspring_sweep.py --grid 10 --revolutions 300 --explore --explore-periods 2000
    python recipes/massspring_sweep.py --list                       # the configurations
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Sequence
from pathlib import Path

import torch
from massspring_explore import analyse, claim_d, claim_e, explore, pooled_kinds, strict_json
from massspring_explore import parse_args as explore_args
from massspring_landscape import (
    add_stepping_arguments,
    complete_run,
    describe_landscape,
    mass_radius,
    new_out_folder,
    plot_grid_landscape,
    stepping,
)

from bodies.massspring import massspring_circuit
from neurobody.analysis import REGIONS, Landscape, phase_grid, phase_wander, random_phases
from neurobody.architectures import PaperConfig
from neurobody.blocks.bifurcation import z_of_mu
from neurobody.blocks.constants import PERIOD
from neurobody.blocks.motor import homosynaptic_weights
from neurobody.recording import Run
from neurobody.simulator import Simulator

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
}
#: the PaperConfig fields the circuit takes per system (per-batch tensors [B]) in a sweep batch
BATCHED = ("ib_sign", "phase_offset", "prestretch", "spindle_weight", "g", "reference_length", "scale_length")
#: the fields that do not enter a run with mu held and learning off (no controller, no performance
#: measure, no plasticity)
UNUSED_WITH_MU_HELD = (
    "ed_rule",
    "initial_ed",
    "learning_target",
    "performance",
    "centers",
    "heights",
    "variance",
    "speed_scale",
)
#: a run still wanders at the end when its phase change per revolution there exceeds this (rad)
WANDERING_STEP = 0.1


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/massspring_sweep"), help="output folder (new)")
    p.add_argument("--configs", default="all", help="comma-separated configuration names (default: all)")
    p.add_argument("--list", action="store_true", help="print the configurations and stop")
    p.add_argument(
        "--resume",
        action="store_true",
        help="reuse the complete runs already in --out (an interrupted sweep goes on where it stopped)",
    )
    p.add_argument("--dt", type=float, default=WORKING.dt, help="the step of every configuration (s)")
    p.add_argument("--seed", type=int, default=0, help="seed of the grid's deviations and the random phases")
    g = p.add_argument_group("1-2: the basic landscape and the wander at mu = 1 (one run per batch)")
    g.add_argument("--grid", type=int, default=6, help="grid points per axis (the paper: 20)")
    g.add_argument("--xi", type=float, default=0.01, help="std of the random deviation of each grid point (rad)")
    g.add_argument("--revolutions", type=float, default=120, help="run length in CPG periods (the paper: > 300)")
    g.add_argument("--wander-runs", type=int, default=4, help="initial conditions of the wander runs")
    g.add_argument("--wander-mu", type=float, default=1.0, help="the mu of the wander runs (1: z = 0.41)")
    g.add_argument("--wander-after", type=float, default=20, help="the transient left out, in revolutions")
    g.add_argument("--late", type=float, default=10, help="the revolutions at the end that tell if a run still moves")
    g.add_argument("--bins", type=int, default=10, help="torus cells per axis for the cells visited")
    g.add_argument("--every", type=int, default=50, help="sample the mass position every this many steps")
    e = p.add_argument_group("3: the exploration (massspring_explore; one run per batch)")
    e.add_argument("--explore", action="store_true", help="also run a short exploration of each configuration")
    e.add_argument("--explore-periods", type=float, default=200, help="exploration length in CPG periods")
    e.add_argument("--explore-seeds", type=int, default=2, help="systems of each kind per configuration")
    e.add_argument("--explore-every", type=int, default=20, help="sample the exploration every this many steps")
    s = p.add_argument_group("stepping")
    add_stepping_arguments(s)
    args = p.parse_args(argv)
    names = list(CONFIGURATIONS) if args.configs == "all" else [n.strip() for n in args.configs.split(",")]
    unknown = [n for n in names if n not in CONFIGURATIONS]
    if unknown:
        p.error(f"unknown configuration(s) {', '.join(unknown)}; choose from {', '.join(CONFIGURATIONS)}")
    args.names = names
    if args.grid < 1 or args.wander_runs < 1 or args.bins < 1 or args.every < 1:
        p.error("--grid, --wander-runs, --bins and --every must be >= 1")
    if not 0 <= args.wander_after < args.revolutions or not 0 < args.late <= args.revolutions:
        p.error("need 0 <= --wander-after < --revolutions and 0 < --late <= --revolutions")
    return args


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
def wander_statistics(args: argparse.Namespace, run: Run, eps_stable: float) -> dict:
    """How much the phases of the wander runs ``run`` (all at mu = ``args.wander_mu``) wander:
    the phase change per revolution and the torus cells visited after the transient, and the
    phase change over the last ``args.late`` revolutions (is the run still moving at the end?)."""
    ev = run.events["phase.phase"]
    n = int(run.records.batch_size[0])
    step, cells = phase_wander(ev.batch, ev.time, ev.values, n, args.wander_after * PERIOD, args.bins)
    late, _ = phase_wander(ev.batch, ev.time, ev.values, n, run.t - args.late * PERIOD, args.bins)
    return {
        "mu": args.wander_mu,
        "z": float(z_of_mu(torch.tensor(args.wander_mu), eps_stable)),
        "runs": n,
        "after_revolutions": args.wander_after,
        "bins": args.bins,
        "mean_phase_step_rad": float(step.nanmean()),
        "cells_visited_fraction": float(cells.mean()),
        "phase_step_per_run": step.tolist(),
        "cells_visited_per_run": cells.tolist(),
        "late_revolutions": args.late,
        "late_phase_step_per_run": late.tolist(),
        "runs_wandering_at_end": int((late > WANDERING_STEP).sum()),
        "final_mass_radius_mean": float(mass_radius(run).mean()),
    }


def landscapes_and_wander(args: argparse.Namespace, configs: dict[str, PaperConfig]) -> tuple[dict, list]:
    """The basic landscape and the wander at mu = ``args.wander_mu`` of every configuration: per
    batch one run holding, per unit, the grid's systems (mu = 0) then the wander runs. Draws
    each configuration's ``landscape.png`` and ``wander.png``.

    Returns the results per configuration name and a description of each batch."""
    # the grid, and one run from the in-phase point (up to the grid's deviation) that tells if it is stable
    grid_phases = torch.cat([phase_grid(args.grid, args.xi, args.seed), phase_grid(1, args.xi, args.seed + 2)])
    wander_phases = random_phases(args.wander_runs, args.seed + 1)
    n_grid, per_unit = len(grid_phases), len(grid_phases) + len(wander_phases)
    duration = args.revolutions * PERIOD
    weights = homosynaptic_weights(3)
    tag = f"{args.revolutions:g} revolutions, dt={args.dt:g}"
    held = {n: with_mu_held(c) for n, c in configs.items()}
    results, described = {}, []
    for i, units in enumerate(batches(held)):
        mu = torch.zeros(per_unit, dtype=torch.float64)
        mu[n_grid:] = args.wander_mu
        config = batch_config([held[u[0]] for u in units], per_unit, fixed_mu=mu.repeat(len(units)), learning=0.0)
        phases = torch.cat([grid_phases, wander_phases]).repeat(len(units), 1)
        circuit = massspring_circuit(config, initial_phase=phases)
        sim = Simulator(circuit, args.dt, record=["body.com_pos"], every=args.every, **stepping(args))
        print(f"landscape batch {i}: {', '.join('='.join(u) for u in units)} ({len(phases)} systems)")
        start = time.perf_counter()
        folder, label = args.out / "runs" / f"landscape_{i}", f"landscape {units}"
        run = complete_run(folder, sim.steps_of(duration), label) if args.resume else None
        run = run or sim.run(circuit.initial_state(len(phases)), duration, out_dir=folder, meta={"label": label})
        wall = time.perf_counter() - start
        described.append({"stage": "landscape", "units": units, "systems": len(phases), "wall_s": wall})
        for u, names in enumerate(units):
            grid = run.select(u * per_unit, u * per_unit + n_grid)
            wander = run.select(u * per_unit + n_grid, (u + 1) * per_unit)
            land = Landscape.from_events(grid.events["phase.phase"], grid_phases[:, 1:3], weights, duration)
            wander_land = Landscape.from_events(wander.events["phase.phase"], wander_phases[:, 1:3], weights, duration)
            result = {
                "landscape": {
                    "grid": args.grid,
                    "revolutions": args.revolutions,
                    **describe_landscape(land, mass_radius(grid)),
                },
                "wander": wander_statistics(args, wander, config.eps_stable),
                "landscape_batch": i,
                "landscape_runs_shared_by": names,
            }
            for name in names:
                results[name] = result
                (args.out / name).mkdir(exist_ok=True)
                title = f"{name}: {args.grid}x{args.grid} grid and (0, 0), mu = 0, {tag}"
                plot_grid_landscape(land, args.out / name / "landscape.png", title)
                title = f"{name}: {len(wander_phases)} runs at mu = {args.wander_mu:g}, {tag}"
                plot_grid_landscape(wander_land, args.out / name / "wander.png", title)
    return results, described


# -- stage 3 ----------------------------------------------------------------------------------------
def explorations(args: argparse.Namespace, configs: dict[str, PaperConfig]) -> tuple[dict, list]:
    """A short exploration of the basic and the learning system for every configuration
    (:func:`massspring_explore.explore`, one run per batch, one block of systems per unit), with
    its statistics and claims (d) and (e). Returns the results per name and the batches."""
    results, described = {}, []
    for i, units in enumerate(batches(configs)):
        options = ["--periods", str(args.explore_periods), "--seeds", str(args.explore_seeds), "--seed", str(args.seed)]
        options += ["--every", str(args.explore_every), "--no-figure8"]
        options += ["--out", str(args.out / "runs" / f"explore_{i}")]
        options += ["--chunk", str(args.chunk)] * (args.chunk is not None)
        flags = {"--eager": args.eager, "--unrolled": args.unrolled, "--no-progress": args.no_progress}
        ex = explore_args(options + [f for f, on in flags.items() if on])
        per_unit = 2 * ex.seeds
        config = batch_config([configs[u[0]] for u in units], per_unit)
        print(f"exploration batch {i}: {', '.join('='.join(u) for u in units)} ({per_unit * len(units)} systems)")
        run, timing = explore(ex, config, copies=len(units), resume=args.resume, label=f"explore {units}")
        described.append({"stage": "explore", "units": units, **timing})
        for u, names in enumerate(units):
            systems, visits, data = analyse(run.select(u * per_unit, (u + 1) * per_unit), ex.seeds)
            kinds = pooled_kinds(visits, data, ex.seeds)
            result = {
                "periods": ex.periods,
                "seeds": ex.seeds,
                "kinds": {k: v["json"] for k, v in kinds.items()},
                "systems": systems,
                "claims": {
                    "d": claim_d(kinds["basic"], systems),
                    "e": claim_e(kinds["basic"], kinds["learning"], systems),
                },
                "explore_batch": i,
                "runs_shared_by": names,
            }
            results.update(dict.fromkeys(names, result))
    return results, described


# -- the table ------------------------------------------------------------------------------------
def _fmt(x: float | None, spec: str = ".2f") -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, spec)


def table_row(name: str, result: dict) -> str:
    """One configuration's row of ``sweep_table.md``."""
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
    if "explore" in result:
        d, e = result["explore"]["claims"]["d"], result["explore"]["claims"]["e"]
        cells += [
            "/".join(str(d["visit_counts"][r]) for r in REGIONS),
            f"{len(d['basic_seeds_locked_for_good'])}/{result['explore']['seeds']}",
            _fmt(sum(e["time_in_A_learning"]) / len(e["time_in_A_learning"])),
            f"{_fmt(e['max_E_basic'])} / {_fmt(e['max_E_learning'])}",
            _fmt(e["max_abs_w_learning"], ".1f"),
        ]
    return "| " + " | ".join(cells) + " |"


def write_table(args: argparse.Namespace, results: dict[str, dict], path: Path) -> str:
    """``sweep_table.md``: the settings, a legend and one row per configuration."""
    head = [
        "configuration",
        "attractors (runs)",
        "converged",
        "end near (0,0)",
        "in-phase stable",
        "drift (rad)",
        "mass radius",
        f"step at mu={args.wander_mu:g} (rad/rev)",
        f"cells visited (% of {args.bins}x{args.bins})",
        "still moving",
    ]
    if args.explore:
        head += ["basic visits A/B/C/D", "basic locked", "learning: time in A", "max E basic / learning", "max abs w"]
    lines = [
        f"# Sweep: {args.grid}x{args.grid} grid and an in-phase run at mu = 0,"
        f" {args.wander_runs} runs at mu = {args.wander_mu:g},"
        f" {args.revolutions:g} revolutions, dt = {args.dt:g}"
        + (
            f"; exploration {args.explore_seeds} seeds x {args.explore_periods:g} periods per kind"
            if args.explore
            else ""
        ),
        "",
        "Attractors: the largest clusters of the converged grid end points (centre (phi_12, phi_13), runs)."
        " In-phase stable: the run started at (0, 0) ends there (also when nothing moves: see the drift, the"
        " mean distance of the grid's end points from their starts). Step and cells: the wander runs' mean"
        " phase change per revolution and the torus cells their Poincare points visit after"
        f" {args.wander_after:g} revolutions; still moving:"
        f" runs whose step over the last {args.late:g} revolutions exceeds {WANDERING_STEP:g} rad.",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
    ]
    lines += [table_row(name, result) for name, result in results.items()]
    text = "\n".join(lines) + "\n"
    path.write_text(text)
    return text


def run_sweep(args: argparse.Namespace) -> dict:
    """Every stage for the configurations ``args.names``; writes each configuration's folder and
    returns the sweep's summary (settings, batches, results per configuration)."""
    configs = {name: CONFIGURATIONS[name][1].with_(dt=args.dt) for name in args.names}
    start = time.perf_counter()
    results, described = landscapes_and_wander(args, configs)
    if args.explore:
        explored, more = explorations(args, configs)
        described += more
        for name in configs:
            results[name] = {**results[name], "explore": explored[name]}
    results = {
        name: {"description": CONFIGURATIONS[name][0], "config": configs[name].summary(), **results[name]}
        for name in configs
    }
    for name, result in results.items():
        (args.out / name / "summary.json").write_text(json.dumps(strict_json(result), indent=1, default=float))
    settings = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    return {
        "settings": settings,
        "batches": described,
        "wall_s": time.perf_counter() - start,
        "configurations": results,
    }


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    if args.list:
        for name, (description, _) in CONFIGURATIONS.items():
            print(f"{name:24s} {description}")
        return {}
    torch.set_num_threads(args.threads)
    new_out_folder(args.out, args.resume, hint=" (or --resume it)")
    summary = run_sweep(args)
    (args.out / "sweep_summary.json").write_text(json.dumps(strict_json(summary), indent=1, default=float))
    print(write_table(args, summary["configurations"], args.out / "sweep_table.md"))
    print(f"wrote {args.out}/<configuration>/, sweep_summary.json, sweep_table.md in {summary['wall_s']:.0f} s")
    return summary


if __name__ == "__main__":
    main()
