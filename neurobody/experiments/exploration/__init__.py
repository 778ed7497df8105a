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

from .claims import exploration_claims, judge_run, rejudge
from .plots import plot_exploration_figures
from .run import exploration_study, explore, figure8, write_visits
from .settings import (
    DEFAULT_PRESET,
    DEFAULT_SETTINGS,
    KINDS,
    LOCK_PERIODS,
    MAIN_JOB,
    PAPER_SCALE,
    QUICK,
    RECORD,
    WARMUP_PERIODS,
    ExplorationSettings,
    ExplorationStudy,
    kind_and_seed,
)
from .statistics import analyse, confirm_locks, pooled, pooled_kinds

__all__ = [
    "DEFAULT_PRESET",
    "DEFAULT_SETTINGS",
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
    "kind_and_seed",
    "plot_exploration_figures",
    "pooled",
    "pooled_kinds",
    "write_visits",
]
