"""The exploration study's settings, sizes and result (sections 4.3-4.4)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from ...analysis import (
    LandscapeSequences,
    Visit,
)
from ..results import ConfigurationResult, unsaved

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


#: the default size: a small study of a few minutes
DEFAULT_SETTINGS = ExplorationSettings()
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
class ExplorationStudy(ConfigurationResult):
    """The exploration study's result (``summary.json`` of ``recipes/massspring_explore.py``):
    per system kind and seed, visit counts and durations per region, residence, max E, the
    fraction of time in A, max |w|, whether exploration stopped for good; the pooled statistics of
    each kind; whether the mechanism works at all and the claims (d)-(f) with their numbers; wall
    times and system-steps per second.

    Not saved (the figures' data): ``visits`` per system, ``data`` (the analysed records),
    ``pooled`` (:func:`pooled_kinds`), ``landscapes`` (Figure 8's) and ``note`` (the
    configuration's departures from the printed model, for the figure titles)."""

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


def kind_and_seed(b: int, seeds: int) -> tuple[str, int]:
    """The kind (basic, learning) and seed of batch element ``b`` of a study of ``seeds`` each."""
    return KINDS[b // seeds], b % seeds
