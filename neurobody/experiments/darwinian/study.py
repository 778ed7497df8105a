"""The Darwinian comparison as one study (``recipes/massspring_darwinian.py``): every arm at equal simulated
time per system, their metrics against the single lineage, ``summary.json``, ``statistics.md``
and a figure of the best E so far against body-time."""

from __future__ import annotations

import argparse
import dataclasses
import logging
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...blocks.constants import PERIOD
from .. import cli
from ..evolution import EvolutionSettings, evolve
from ..results import Result, unsaved
from ..robot_registry import load_robot
from ..runs import new_out_folder
from .run import DarwinianSettings, robot_scale, run_arm
from .statistics import arm_metrics, best_curves, cma_metrics, compare_arms, statistics_table

logger = logging.getLogger(__name__)

__all__ = ["DarwinianStudy", "darwinian_main", "darwinian_study", "plot_best_curves", "pooled_table"]


@dataclass
class DarwinianStudy(Result):
    """The comparison's result (``summary.json``): the settings, the body, the budget of
    simulated body-time per system, each arm's per-system metrics and wall time, and each variant
    against the single lineage (values, differences, 95% bootstrap intervals over systems,
    permutation p-values); ``table`` is ``statistics.md``. Not saved: ``curves`` (the figure's)."""

    settings: dict[str, Any]
    body: str
    budget_s: float
    threshold: float
    speed_scale: float | None
    systems: dict[str, list[dict[str, float]]]
    wall_s: dict[str, float]
    comparison: dict[str, dict[str, Any]]
    table: str = ""
    curves: dict[str, tuple[np.ndarray, np.ndarray]] | None = unsaved()


def darwinian_study(settings: DarwinianSettings) -> DarwinianStudy:
    """Run every arm of ``settings`` and compare each with the single lineage (which always runs)."""
    s = settings
    arms = ("single",) + tuple(a for a in s.arms if a != "single")
    scales = robot_scale(s) if s.robot else None
    period = PERIOD * (scales[0] if scales else 1.0)
    budget = s.periods * period
    robot = load_robot(s.robot) if s.robot else None
    systems, walls, curves = {}, {}, {}
    for arm in arms:
        if arm == "cma_es":
            start = time.perf_counter()
            search = evolve(
                robot,
                EvolutionSettings(
                    seeds=s.systems,
                    seed=s.seed,
                    budget=budget,
                    thresholds=(s.reach,),
                    good=s.good,
                    gait_radius=s.gait_radius,
                    every=s.every,
                    speed_scale=scales[1],
                    stepping=s.stepping,
                ),
                scales[1],
                progress=False,
            )
            systems[arm] = cma_metrics(search, s.reach, budget, s.good, s.gait_radius)
            best = np.maximum.accumulate(np.nan_to_num(search.e, nan=0.0).clip(min=0.0), axis=1)
            curves[arm], walls[arm] = (best, search.times), time.perf_counter() - start
            continue
        ran = run_arm(s, arm, scales)
        limbs = robot.limb_muscles if robot else None
        systems[arm] = arm_metrics(ran.records, ran.bodies, s.reach, budget, limbs, period, s.good, s.gait_radius)
        curves[arm], walls[arm] = best_curves(ran.records, ran.bodies), ran.wall_s
        logger.info(f"darwinian {s.robot or 'massspring'} {arm}: {ran.wall_s:.0f} s wall")
    comparison = compare_arms(systems, seed=s.seed)
    body = s.robot or "massspring"
    scale = f"{s.systems} systems per arm x {s.periods:g} CPG periods ({budget:.0f} s) of body-time, seed {s.seed}"
    return DarwinianStudy(
        settings=asdict(s),
        body=body,
        budget_s=budget,
        threshold=s.reach,
        speed_scale=scales[1] if scales else None,
        systems=systems,
        wall_s=walls,
        comparison=comparison,
        table=statistics_table(comparison, body, scale),
        curves=curves,
    )


def plot_best_curves(study: DarwinianStudy, path: str | Path) -> None:
    """The best E so far in stable visits against simulated body-time per system: each arm's
    median over systems and its interquartile band."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for arm, (best, t) in study.curves.items():
        low, mid, high = np.percentile(best, [25, 50, 75], axis=0)
        (line,) = ax.plot(t, mid, label=arm, drawstyle="steps-post")
        ax.fill_between(t, low, high, step="post", alpha=0.2, color=line.get_color())
    ax.axhline(study.threshold, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("simulated body-time (s)")
    ax.set_ylabel("best E so far (stable visits; CMA-ES: episodes)")
    ax.set_title(f"Darwinian variants on the {study.body}: median and quartiles over systems", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def pooled_table(folders: Sequence[str | Path]) -> str:
    """The comparison of several studies' systems pooled (e.g. two seeds of one setting, so 2 x 16
    systems per arm), as :func:`~.statistics.statistics_table` writes it.

    Raises:
        ValueError: the studies differ in body, budget or arms.
    """
    studies = [DarwinianStudy.load(Path(f) / "summary.json") for f in folders]
    first = studies[0]
    for other in studies[1:]:
        if (other.body, other.budget_s, list(other.systems)) != (first.body, first.budget_s, list(first.systems)):
            raise ValueError(f"the studies in {list(map(str, folders))} differ in body, budget or arms: not pooled")
    systems = {arm: [m for st in studies for m in st.systems[arm]] for arm in first.systems}
    seeds = ", ".join(str(st.settings["seed"]) for st in studies)
    count = len(systems["single"])
    scale = (
        f"{count} systems per arm x {first.settings['periods']:g} CPG periods ({first.budget_s:.0f} s), seeds {seeds}"
    )
    return statistics_table(compare_arms(systems), first.body, scale)


def darwinian_main(argv: Sequence[str] | None = None, doc: str | None = None) -> dict:
    """The recipe's command line: :class:`DarwinianSettings`' options and ``--out``; writes
    ``summary.json``, ``statistics.md`` and ``best_so_far.png`` there."""
    p = cli.recipe_parser(doc or __doc__, out="runs/darwinian")
    cli.add_settings_arguments(p, DarwinianSettings)
    args = cli.parse(p, argv)
    settings = cli.checked_settings(p, args, DarwinianSettings)
    out = Path(args.out)
    new_out_folder(out)
    (out / "arguments.json").write_text(_arguments(args))
    study = darwinian_study(settings)
    study.save(out / "summary.json")
    (out / "statistics.md").write_text(study.table)
    plot_best_curves(study, out / "best_so_far.png")
    logger.info(study.table)
    return study.to_json()


def _arguments(args: argparse.Namespace) -> str:
    """The options as a settings file for ``--config``."""
    import json

    fields = {f.name for f in dataclasses.fields(DarwinianSettings)}
    return json.dumps({k: v for k, v in vars(args).items() if k in fields}, indent=1)
