"""A sweep over the paper's ambiguous choices on the mass-spring system: for each named reading
of the paper (``--list``), its basic landscape, its wander at maximal chaoticity and, with
``--explore``, a short exploration's statistics, with ``--lock`` its lock analysis
(:mod:`neurobody.experiments.sweep` says what each stage measures and how the configurations
share batches).

Every configuration runs at the sweep's ``--dt`` (0.01 by default, the printed model too, whose
own is 0.001; an earlier screen found the same landscapes at dt = 0.001, 0.01 and 0.02). Each
batch is a task that writes its own run folder: with Ray installed (``pip install -e ".[ray]"``)
the batches run as Ray tasks on a local Ray using this machine's cores (``--ray-cpus`` to use
fewer, ``--ray-address`` for a cluster), else, or with ``--workers local``, one after the other
in this process; ``--resume`` skips the batches whose runs are complete either way.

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

import torch

from neurobody.experiments import cli
from neurobody.experiments.runs import new_out_folder
from neurobody.experiments.sweep import (
    CONFIGURATIONS,
    SweepSettings,
    configuration_names,
    plot_sweep_figures,
    sweep,
    write_configuration_summaries,
    write_table,
)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    """The options, with ``settings`` (:class:`SweepSettings`) and ``workers`` built."""
    p = cli.recipe_parser(__doc__, "runs/massspring_sweep")
    p.add_argument("--list", action="store_true", help="print the configurations and stop")
    p.add_argument("--resume", action="store_true", help="reuse the complete runs already in --out")
    names = {"flag": "--configs", "type": configuration_names, "default": "all", "metavar": "NAME,NAME,..."}
    cli.add_settings_arguments(p, SweepSettings, options={"names": names})
    cli.add_stepping_arguments(p.add_argument_group("stepping"))
    cli.add_worker_arguments(p.add_argument_group("workers (each batch a task; its run folder its own)"))
    args = cli.parse(p, argv)
    try:
        args.settings, args.workers = cli.settings_from(args, SweepSettings), cli.workers_of(args)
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
    result = sweep(args.settings, args.out, cli.stepping_of(args), args.resume, args.workers)
    write_configuration_summaries(result, args.out)
    plot_sweep_figures(result, args.out)
    result.save(args.out / "sweep_summary.json")
    print(write_table(result, args.out / "sweep_table.md"))
    print(f"wrote {args.out}/<configuration>/, sweep_summary.json, sweep_table.md in {result.wall_s:.0f} s")
    return result.to_json()


if __name__ == "__main__":
    main()
