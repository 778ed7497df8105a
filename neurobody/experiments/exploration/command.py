"""The exploration study's command line (``recipes/massspring_explore.py``): its options from
:class:`ExplorationSettings` and the paper's readings, and what the recipe writes."""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import torch

from ...architectures import PaperConfig
from ...blocks.phase import DEFINITIONS
from .. import cli
from ..claims import claims_table
from ..metrics import LOGGERS, log_exploration, make_logger
from ..runs import new_out_folder
from .claims import rejudge
from .plots import plot_exploration_figures
from .run import exploration_study
from .settings import DEFAULT_PRESET, MAIN_JOB, PAPER_SCALE, QUICK, ExplorationSettings

logger = logging.getLogger(__name__)

__all__ = ["READINGS", "exploration_main", "exploration_parser", "reading_config"]

#: the readings of the paper the command line sets: PaperConfig fields and their options
READINGS: dict[str, dict[str, Any]] = {
    "ib_sign": {"type": float, "help": "sign of S^Ib in eq (4) (working: -1, printed: +1)"},
    "ed_rule": {"choices": ("text", "printed"), "help": "the reading of eq (10)"},
    "amplitude": {"choices": ("rms", "abs"), "help": "the reading of eq (6)"},
    "phase_definition": {"choices": DEFINITIONS, "help": "the phase read-out"},
    "phase_offset": {"type": float, "help": "the angle read-out's offset (rad; default pi)"},
    "learning_target": {"choices": ("alpha", "drive"), "help": "eq (11)'s target"},
    "weight_bound": {"help": "bound on each reflex weight row's norm (none: eq 11 as printed; exploring preset: 4)"},
    "weight_decay": {"type": float, "help": "pull of the reflex weights towards the homosynaptic ones (1/s)"},
    "prestretch": {"type": float, "help": "anchor distance in rest lengths (working: 2, printed: 1)"},
    "variance": {
        "type": float,
        "help": "sigma^2 of eq (20)'s Gaussians (the caption's 0.4; 0.2 reads 0.4 as the exponent's 2 sigma^2)",
    },
    "dt": {"type": float, "help": "step (s); default: the configuration's (0.01)"},
}
PRESET_HELP = (
    "the configuration to start from: authors_aspiration (the default: every printed value with the two-level"
    " aspiration of the authors' later simulator, no departure without a source), authors (that and the authors'"
    " learning rule and phase measurement), exploring and first_exploring (departures found by screening), working"
    " (every printed value, the readings that make the model move; its basic systems lock), printed (the model as"
    " printed; it does not work)"
)


def exploration_parser(doc: str) -> argparse.ArgumentParser:
    """The options: :class:`ExplorationSettings`' (unset: the size's, ``--quick``,
    ``--paper-scale`` or the main job's), the readings (:data:`READINGS`), stepping, logger."""
    p = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/massspring_explore"), help="output folder (new)")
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
    # unset sizes take the chosen size's values
    unset = {f.name: None for f in dataclasses.fields(ExplorationSettings) if not isinstance(f.default, bool)}
    cli.add_settings_arguments(
        p.add_argument_group("sizes (default: the main job's)"), ExplorationSettings, defaults=unset
    )
    g = p.add_argument_group(f"readings of the paper (PaperConfig fields; default: the {DEFAULT_PRESET} preset)")
    cli.add_preset_arguments(g, help=PRESET_HELP)
    for name, options in READINGS.items():
        g.add_argument(f"--{name.replace('_', '-')}", **options)
    s = p.add_argument_group("stepping")
    # the main job's one batch takes both cores of the machine it is sized for
    cli.add_stepping_arguments(s, threads=min(2, os.cpu_count() or 1))
    p.add_argument(
        "--logger",
        choices=LOGGERS,
        default="csv",
        help="also log E, mu, E_d and the visits per system to a TorchRL logger in --out/logs (default csv)",
    )
    return p


def reading_config(args: argparse.Namespace) -> tuple[str, PaperConfig]:
    """The configuration's name and the chosen preset with the readings given (:data:`READINGS`)."""
    name, config = cli.preset_config(args)
    changes = {k: getattr(args, k) for k in READINGS if getattr(args, k) is not None}
    if "weight_bound" in changes:  # none (or inf): unbounded, eq (11) as printed
        bound = changes["weight_bound"]
        changes["weight_bound"] = None if bound.lower() in ("none", "inf") else float(bound)
    return name, config.with_(**changes)


def exploration_main(argv: Sequence[str] | None = None, doc: str | None = None) -> dict:
    """The exploration recipe: parse ``argv``; with ``--analyse STUDY`` judge STUDY again
    (``claims.json``, ``claims.md``), else run :func:`exploration_study` into a new ``--out``,
    draw its figures, log its series and write ``summary.json`` and ``claims.md``; returns the
    summary (or the judgement)."""
    p = exploration_parser(doc or __doc__)
    args = cli.parse(p, argv)
    size = PAPER_SCALE if args.paper_scale else QUICK if args.quick else MAIN_JOB
    given = {
        f.name: getattr(size, f.name) for f in dataclasses.fields(ExplorationSettings) if getattr(args, f.name) is None
    }
    try:
        settings = cli.settings_from(args, ExplorationSettings, **given)
    except ValueError as err:
        p.error(str(err))
    torch.set_num_threads(args.threads)
    stepping = cli.stepping_of(args)
    if args.analyse is not None:
        judged = rejudge(args.analyse, settings.lock_check, stepping)
        (args.analyse / "claims.json").write_text(json.dumps(judged, indent=1, default=float))
        table = claims_table(judged["claims"])
        (args.analyse / "claims.md").write_text(table + "\n")
        logger.info(f"configuration: {judged['configuration']}; unsourced departures: {judged['unsourced'] or 'none'}")
        logger.info(table)
        return judged
    new_out_folder(args.out)
    configuration, config = reading_config(args)
    study = exploration_study(config, args.out, settings, stepping, configuration)
    plot_exploration_figures(study, args.out)
    metrics_logger = make_logger(args.logger, args.out / "logs", "exploration")
    if metrics_logger is not None:
        log_exploration(study, metrics_logger, config.dt)
    study.save(args.out / "summary.json")
    timing = study.exploration
    logger.info(
        f"exploration: compile {timing['compile_s']:.0f} s, run {timing['wall_s']:.0f} s,"
        f" {timing['system_steps_per_s']:.0f} system-steps/s ({timing['us_per_batch_step']:.0f} us per batch step)"
    )
    (args.out / "claims.md").write_text(study.table + "\n")
    logger.info(f"configuration: {configuration}; {config.departure_note(None)}")
    logger.info(study.table)
    logger.info(f"wrote {args.out}/fig6-9 PNGs, visits.csv, summary.json")
    return study.to_json()
