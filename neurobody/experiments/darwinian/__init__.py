"""A Darwinian variant of the paper's learning (beyond the paper, sections 5-6's further work):
the archive of the best stable visits and the island model (:mod:`neurobody.blocks.archive`)
against the paper's single lineage at equal simulated time, on the mass-spring or a robot.

* :mod:`.run` -- the settings and the arms' runs;
* :mod:`.statistics` -- the metrics per system and their comparison;
* :mod:`.study` -- the study, its figure and its command line.
"""

from .run import ARMS, Arm, DarwinianSettings, arm_config, migration_between, run_arm, run_segments
from .statistics import METRICS, arm_metrics, best_curves, cma_metrics, compare_arms, statistics_table
from .study import DarwinianStudy, darwinian_main, darwinian_study, plot_best_curves, pooled_table

__all__ = [
    "ARMS",
    "METRICS",
    "Arm",
    "DarwinianSettings",
    "DarwinianStudy",
    "arm_config",
    "arm_metrics",
    "best_curves",
    "cma_metrics",
    "compare_arms",
    "darwinian_main",
    "darwinian_study",
    "migration_between",
    "plot_best_curves",
    "pooled_table",
    "run_arm",
    "run_segments",
    "statistics_table",
]
