"""Chaotic exploration of the mass-spring system, without and with reflex learning (sections 4.3-4.4,
Figures 6-9).

The basic system (homosynaptic unit reflex weights, learning off) and the system with reflex
learning (eqs 11-12) explore the paper's performance landscape (eqs 20-23: four Gaussians of
variance 0.4 with peaks A 1.0, B 0.8, C 0.6, D 0.4 at Figure 5's positions) through the
performance-driven bifurcation of eqs (8)-(10). ``--seeds`` systems of each kind start from
random phases (a seeded generator; seed ``i`` of both kinds starts from the same phases) and all
are stepped together as one batch (``PaperConfig.learning`` a 0/1 tensor per system); the study is
:func:`neurobody.experiments.exploration.exploration_study`.

A *visit* is a stretch of the stable regime (mu < 0.001), assigned to the quadrant A-D holding
most of its samples (:mod:`neurobody.analysis.visits`). The first two periods (before the first
phase measurement) are left out of the statistics.

Writes to ``--out``:

* ``fig6_epochs.png``: mu, E and E_d, z and the phases around a few visits of one system;
* ``fig7_basic_points.png``, ``fig7_learning_points.png``: the points visited in the stable
  regime, coloured by region; ``fig7_region_bars.png`` (visit duration and count per region),
  ``fig7_performance_histograms.png`` (visits per bin of their highest performance);
* ``fig9_{basic,learning}_points.png`` (visited points coloured by performance),
  ``fig9_{basic,learning}_maxima.png`` (the highest point of each visit) and
  ``fig9_{basic,learning}_zoom.png`` (the 3rd quadrant, region A, magnified);
* ``fig8_landscapes.png`` (unless ``--no-figure8``): the landscape deformation of section 4.4,
  one row per sequence (A: learning again and again for region A's centre, held by hand;
  B: learning for the pattern the system entrained to on the previous landscape), the basic
  landscape S first (:mod:`neurobody.analysis.landscape_learning`);
* ``run/`` (the streamed TensorDict logs, events and final state), ``visits.csv`` and
  ``summary.json``: per system kind and seed, visit counts and durations per region, residence,
  max E, the fraction of time in A, max |w|, whether exploration stopped for good (no exit after
  a last entry into the stable regime at least 100 periods, or a tenth of the run, before its
  end), whether the mechanism works at all (no basic system locked, all four regions visited, mu
  above 0.95 in every system, learning longer in A), the claims (d)-(f) of the reproduction with
  their numbers, wall times and system-steps per second;
* ``logs/exploration/``: E, mu, E_d and the visits of every system as scalars of a TorchRL logger
  (``--logger``: CSV files by default, TensorBoard or Weights & Biases when installed).

    python recipes/massspring_explore.py                      # the main job: 16 + 16 x 10^4 periods, minutes
    python recipes/massspring_explore.py --seeds 16 --periods 10000 --every 100 --no-figure8
    python recipes/massspring_explore.py --paper-scale --no-figure8   # 16 + 16 x 1.25e5 periods
    python recipes/massspring_explore.py --analyse runs/massspring_explore   # judge a finished study again
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import torch

from neurobody.architectures import PaperConfig
from neurobody.architectures.paper import PRESETS, with_settings
from neurobody.blocks.phase import DEFINITIONS
from neurobody.experiments.claims import claims_table
from neurobody.experiments.cli import add_stepping_arguments, stepping_of
from neurobody.experiments.exploration import (
    DEFAULT_PRESET,
    MAIN_JOB,
    PAPER_SCALE,
    QUICK,
    ExplorationSettings,
    exploration_study,
    plot_exploration_figures,
    rejudge,
)
from neurobody.experiments.metrics import LOGGERS, log_exploration, make_logger
from neurobody.experiments.runs import new_out_folder

SMALL = MAIN_JOB
#: the options that take the size's value (``MAIN_JOB``, ``QUICK`` or ``PAPER_SCALE``) when unset
PRESET = (
    "periods",
    "seeds",
    "every",
    "fig8_grid",
    "fig8_revolutions",
    "fig8_learn",
    "fig8_steps",
    "fig8_sequences",
    "lock_check",
)
#: the readings of the paper the command line sets (PaperConfig fields)
READINGS = (
    "ib_sign",
    "ed_rule",
    "amplitude",
    "phase_definition",
    "phase_offset",
    "learning_target",
    "prestretch",
    "variance",
    "weight_decay",
)


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/massspring_explore"), help="output folder (new)")
    p.add_argument("--periods", type=float, help=f"run length in CPG periods per system (default {SMALL.periods:g})")
    p.add_argument("--seeds", type=int, help=f"systems of each kind (default {SMALL.seeds})")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial phases and of Figure 8's grid")
    p.add_argument("--dt", type=float, default=None, help="step (s); default: the configuration's (0.01)")
    p.add_argument("--every", type=int, help=f"sample the logs every this many steps (default {SMALL.every})")
    size = p.add_mutually_exclusive_group()
    size.add_argument(
        "--paper-scale",
        action="store_true",
        help=f"the paper's scale: {PAPER_SCALE.periods:g} periods per system (> 1.2e5), {PAPER_SCALE.seeds} systems"
        " of each kind, samples every 100 steps (about 6 GB of logs), Figure 8 on a 20x20 grid for 300 revolutions,"
        " 5 steps, eight times. The exploration takes about 40 minutes on 2 cores (use --no-figure8 for it alone),"
        " Figure 8 at that size about two hours more",
    )
    size.add_argument(
        "--quick",
        action="store_true",
        help="a tiny size for the tests (2 + 2 systems x 30 periods, a 2 x 2 Figure 8): seconds, and verdicts"
        " that mean nothing",
    )
    p.add_argument(
        "--analyse",
        type=Path,
        metavar="STUDY",
        help="run nothing: judge the finished study in STUDY again (its summary.json and run/) with this"
        " version's statistics; prints the table and writes STUDY/claims.json and STUDY/claims.md",
    )
    g = p.add_argument_group(f"readings of the paper (PaperConfig fields; default: the {DEFAULT_PRESET} preset)")
    g.add_argument(
        "--preset",
        choices=tuple(PRESETS),
        default=DEFAULT_PRESET,
        help="the configuration to start from: authors_aspiration (the default: every printed value with the"
        " two-level aspiration of the authors' later simulator, no departure without a source), authors (that"
        " and the authors' learning rule and phase measurement), exploring and first_exploring (departures found"
        " by screening), working (every printed value, the readings that make the model move; its basic systems"
        " lock), printed (the model as printed; it does not work)",
    )
    g.add_argument("--printed", action="store_true", help="the same as --preset printed")
    g.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=JSON",
        help="set any PaperConfig field, e.g. --set g=0.1 --set 'centers=[[-1.4,-1.3],[-1.9,1.5],[1.5,-1.9],[1.8,1.8]]'"
        " (repeatable; applied after the preset and before the options below)",
    )
    g.add_argument("--ib-sign", type=float, help="sign of S^Ib in eq (4) (working: -1, printed: +1)")
    g.add_argument("--ed-rule", choices=("text", "printed"), help="the reading of eq (10)")
    g.add_argument("--amplitude", choices=("rms", "abs"), help="the reading of eq (6)")
    g.add_argument("--phase-definition", choices=DEFINITIONS, help="the phase read-out")
    g.add_argument("--phase-offset", type=float, help="the angle read-out's offset (rad; default pi)")
    g.add_argument("--learning-target", choices=("alpha", "drive"), help="eq (11)'s target")
    g.add_argument(
        "--weight-bound",
        help="bound on each reflex weight row's norm (none: eq 11 as printed; exploring preset: 4)",
    )
    g.add_argument("--weight-decay", type=float, help="pull of the reflex weights towards the homosynaptic ones (1/s)")
    g.add_argument("--prestretch", type=float, help="anchor distance in rest lengths (working: 2, printed: 1)")
    g.add_argument(
        "--variance",
        type=float,
        help="sigma^2 of eq (20)'s Gaussians (the caption's 0.4; 0.2 reads 0.4 as the exponent's 2 sigma^2)",
    )
    f = p.add_argument_group("Figure 8 (landscape deformation by learning)")
    f.add_argument("--no-figure8", action="store_true", help="skip Figure 8")
    f.add_argument("--fig8-grid", type=int, help=f"grid points per axis (default {SMALL.fig8_grid}; paper 20)")
    f.add_argument("--fig8-revolutions", type=float, help="landscape run length in periods (paper: > 300)")
    f.add_argument("--fig8-learn", type=float, help="learning time per step in periods")
    f.add_argument("--fig8-steps", type=int, help="learning steps per sequence (paper: 2 for A, 5 for B)")
    f.add_argument(
        "--fig8-sequences",
        type=int,
        help=f"independent Figure 8 runs (grid seeds seed x this + 0, 1, ...) for claim (f)'s interval"
        f" (default {SMALL.fig8_sequences})",
    )
    p.add_argument(
        "--lock-check",
        type=float,
        help="periods a system that ends the run stable is stepped on to confirm its lock"
        f" (default {SMALL.lock_check:g})",
    )
    s = p.add_argument_group("stepping")
    # the main job's one batch takes both cores of the machine it is sized for
    add_stepping_arguments(s, threads=min(2, os.cpu_count() or 1))
    s.add_argument("--epoch-system", type=int, help="the system of Figure 6 (default: the one with most visits)")
    p.add_argument(
        "--logger",
        choices=LOGGERS,
        default="csv",
        help="also log E, mu, E_d and the visits per system to a TorchRL logger in --out/logs (default csv)",
    )
    args = p.parse_args(argv)
    preset = PAPER_SCALE if args.paper_scale else QUICK if args.quick else SMALL
    for key in PRESET:
        if getattr(args, key) is None:
            setattr(args, key, getattr(preset, key))
    try:
        args.settings = settings_of(args)
    except ValueError as err:
        p.error(str(err))
    return args


def settings_of(args: argparse.Namespace) -> ExplorationSettings:
    return ExplorationSettings(
        **{key: getattr(args, key) for key in PRESET},
        seed=args.seed,
        figure8=not args.no_figure8,
        epoch_system=args.epoch_system,
    )


def make_config(args: argparse.Namespace) -> PaperConfig:
    """The chosen preset (``--preset``, or ``--printed``) with the readings given on the command line."""
    config = with_settings(PRESETS["printed" if args.printed else args.preset](), args.set)
    changes = {k: getattr(args, k) for k in READINGS if getattr(args, k) is not None}
    if args.weight_bound is not None:
        changes["weight_bound"] = None if args.weight_bound.lower() in ("none", "inf") else float(args.weight_bound)
    if args.dt is not None:
        changes["dt"] = args.dt
    return config.with_(**changes)


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.analyse is not None:
        judged = rejudge(args.analyse, args.settings.lock_check, stepping_of(args))
        (args.analyse / "claims.json").write_text(json.dumps(judged, indent=1, default=float))
        table = claims_table(judged["claims"])
        (args.analyse / "claims.md").write_text(table + "\n")
        print(f"configuration: {judged['configuration']}; unsourced departures: {judged['unsourced'] or 'none'}")
        print(table)
        return judged
    new_out_folder(args.out)
    configuration = "printed" if args.printed else args.preset
    config = make_config(args)
    study = exploration_study(config, args.out, args.settings, stepping_of(args), configuration)
    plot_exploration_figures(study, args.out)
    logger = make_logger(args.logger, args.out / "logs", "exploration")
    if logger is not None:
        log_exploration(study, logger, config.dt)
    study.save(args.out / "summary.json")
    timing = study.exploration
    print(
        f"exploration: compile {timing['compile_s']:.0f} s, run {timing['wall_s']:.0f} s,"
        f" {timing['system_steps_per_s']:.0f} system-steps/s ({timing['us_per_batch_step']:.0f} us per batch step)"
    )
    (args.out / "claims.md").write_text(study.table + "\n")
    print(f"configuration: {configuration}; {config.departure_note(None)}")
    print(study.table)
    print(f"wrote {args.out}/fig6-9 PNGs, visits.csv, summary.json")
    return study.to_json()


if __name__ == "__main__":
    main()
