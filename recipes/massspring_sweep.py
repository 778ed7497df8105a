"""A sweep over the paper's ambiguous choices on the mass-spring system (the library code is
:mod:`neurobody.experiments.sweep`).

Each named configuration below is one reading of the paper (:class:`PaperConfig` fields; the
geometry is the body's pre-stretch). For each, the sweep reports:

1. *the basic landscape* (Figure 4's procedure, ``massspring_landscape.py``): a grid of initial
   phases and one run from the in-phase point (0, 0) (each moved by a small random deviation), at
   mu = 0 with learning off; the clusters of the converged end points (the attractors), how many
   runs end near (0, 0) and whether the run started there stays (the in-phase state is stable),
   the mass's radius at the end;
2. *the wander at maximal chaoticity*: a few runs from random phases with mu held at 1 (z =
   0.41, Figure 3's right end): the mean phase change per revolution of CPG 1 and the fraction
   of the torus cells the Poincare points visit, after a transient, and how many runs still
   move at the end (their phase change over the last revolutions above 0.1 rad);
3. with ``--explore``, *the exploration statistics* of a short exploration of the basic and the
   learning system (``massspring_explore.py``): visits per region, residence in A, the highest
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

The default runs every configuration of :data:`~neurobody.experiments.sweep.CONFIGURATIONS`
(15), stages 1-2: one compiled run per circuit, the configurations that share a circuit side by side
in one batch. ``--explore`` adds one compiled run per circuit of the full configurations.

Each batch is a task that writes its own run folder: with Ray installed (``pip install -e
".[ray]"``) the batches run as Ray tasks on a local Ray using this machine's cores (``--ray-cpus``
to use fewer, ``--ray-address`` for a cluster), else, or with ``--workers local``, one after the
other in this process; ``--resume`` skips the batches whose runs are complete either way.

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
from pathlib import Path

import torch

from neurobody.experiments.cli import add_stepping_arguments, stepping_of
from neurobody.experiments.parallel import BACKENDS, Workers
from neurobody.experiments.runs import new_out_folder
from neurobody.experiments.sweep import (
    CONFIGURATIONS,
    SweepSettings,
    plot_sweep_figures,
    sweep,
    write_configuration_summaries,
    write_table,
)

DEFAULT = SweepSettings()


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    d = DEFAULT
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/massspring_sweep"), help="output folder (new)")
    p.add_argument("--configs", default="all", help="comma-separated configuration names (default: all)")
    p.add_argument("--list", action="store_true", help="print the configurations and stop")
    p.add_argument(
        "--resume",
        action="store_true",
        help="reuse the complete runs already in --out (an interrupted sweep goes on where it stopped)",
    )
    p.add_argument("--dt", type=float, default=d.dt, help="the step of every configuration (s)")
    p.add_argument("--seed", type=int, default=d.seed, help="seed of the grid's deviations and the random phases")
    g = p.add_argument_group("1-2: the basic landscape and the wander at mu = 1 (one run per batch)")
    g.add_argument("--grid", type=int, default=d.grid, help="grid points per axis (the paper: 20)")
    g.add_argument("--xi", type=float, default=d.xi, help="std of the random deviation of each grid point (rad)")
    g.add_argument("--revolutions", type=float, default=d.revolutions, help="run length in CPG periods (paper: > 300)")
    g.add_argument("--wander-runs", type=int, default=d.wander_runs, help="initial conditions of the wander runs")
    g.add_argument("--wander-mu", type=float, default=d.wander_mu, help="the mu of the wander runs (1: z = 0.41)")
    g.add_argument("--wander-after", type=float, default=d.wander_after, help="the transient left out, in revolutions")
    g.add_argument(
        "--late", type=float, default=d.late, help="the revolutions at the end that tell if a run still moves"
    )
    g.add_argument("--bins", type=int, default=d.bins, help="torus cells per axis for the cells visited")
    g.add_argument("--every", type=int, default=d.every, help="sample the mass position every this many steps")
    k = p.add_argument_group("the lock analysis (neurobody.analysis.lock)")
    k.add_argument("--lock", action="store_true", help="also run the lock analysis of each configuration")
    k.add_argument("--lock-runs", type=int, default=d.lock_runs, help="runs per wave and mu")
    k.add_argument("--lock-revolutions", type=float, default=d.lock_revolutions, help="length of each held run")
    e = p.add_argument_group("3: the exploration (massspring_explore; one run per batch)")
    e.add_argument("--explore", action="store_true", help="also run a short exploration of each configuration")
    e.add_argument("--explore-periods", type=float, default=d.explore_periods, help="exploration length in periods")
    e.add_argument("--explore-seeds", type=int, default=d.explore_seeds, help="systems of each kind per configuration")
    e.add_argument("--explore-every", type=int, default=d.explore_every, help="sample every this many steps")
    s = p.add_argument_group("stepping")
    add_stepping_arguments(s)
    w = p.add_argument_group("workers (each batch a task; its run folder its own)")
    w.add_argument(
        "--workers",
        choices=BACKENDS,
        default="auto",
        help="auto: Ray tasks when Ray is installed (the ray extra), else one process (default auto)",
    )
    w.add_argument("--ray-address", help="a running Ray cluster's address (default: a local Ray on this machine)")
    w.add_argument("--ray-cpus", type=int, help="CPUs of the local Ray (default: all; each task takes one)")
    args = p.parse_args(argv)
    names = list(CONFIGURATIONS) if args.configs == "all" else [n.strip() for n in args.configs.split(",")]
    fields = ("dt", "seed", "grid", "xi", "revolutions", "wander_runs", "wander_mu", "wander_after", "late", "bins")
    fields += ("every", "explore", "explore_periods", "explore_seeds", "explore_every")
    fields += ("lock", "lock_runs", "lock_revolutions")
    try:
        args.settings = SweepSettings(names=tuple(names), **{f: getattr(args, f) for f in fields})
        args.workers = Workers(args.workers, args.ray_address, args.ray_cpus, args.threads)
    except ValueError as err:
        p.error(str(err))
    return args


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    if args.list:
        for name, (description, _) in CONFIGURATIONS.items():
            print(f"{name:24s} {description}")
        return {}
    torch.set_num_threads(args.threads)
    new_out_folder(args.out, args.resume, hint=" (or --resume it)")
    result = sweep(args.settings, args.out, stepping_of(args), args.resume, args.workers)
    write_configuration_summaries(result, args.out)
    plot_sweep_figures(result, args.out)
    result.save(args.out / "sweep_summary.json")
    print(write_table(result, args.out / "sweep_table.md"))
    print(f"wrote {args.out}/<configuration>/, sweep_summary.json, sweep_table.md in {result.wall_s:.0f} s")
    return result.to_json()


if __name__ == "__main__":
    main()
