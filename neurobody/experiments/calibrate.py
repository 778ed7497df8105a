"""The calibration of the mass-spring model's open parameters to the paper's basic-system figures
by CMA-ES (``recipes/massspring_calibrate.py``).

The paper gives several parameters only as "chosen after preliminary experiments" and one of its
models does not work as printed. :func:`calibration_study` fits the chosen parameters (each
within the bounds of :data:`SPACE`; the printed value, where there is one, is the start and a
fitted value away from it a departure) to what the paper publishes about the basic system
(:mod:`neurobody.analysis.paper_fit`): Figure 4's attractors and unstable in-phase point, Figure
5's least stable region A, Figure 3's waves stable at mu = 0.9, weakly chaotic near 0.96 and
chaotic at 1. Every generation is one compiled batch; with Ray the generation's candidates are
split into Ray tasks, one batch each (:func:`~neurobody.experiments.parallel.split_evaluate`).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from ..analysis.paper_fit import DEFAULT_WEIGHTS, paper_objective
from ..analysis.plotting_massspring import plot_calibration_history
from ..architectures import PaperConfig
from ..calibration import CalibrationResult, FreeParameter, calibrate
from .massspring import massspring_circuit
from .parallel import Workers, ray_session, split_evaluate

__all__ = ["SPACE", "CalibrationSettings", "CalibrationStudy", "calibration_study"]

#: What may be fitted: bounds, the printed value (None: the paper prints none that works) and the start.
SPACE = {
    "eps_coupling": FreeParameter("eps_coupling", 0.011, 0.2, printed=0.022),
    "delta": FreeParameter("delta", 0.004, 0.06, printed=0.013),
    "prestretch": FreeParameter("prestretch", 1.5, 3.0, printed=None, start=2.0),
    "g": FreeParameter("g", 0.03, 0.4, printed=0.1),
    "damping": FreeParameter("damping", 0.5, 4.0, printed=2.0),
    "mass": FreeParameter("mass", 0.5, 2.0, printed=1.0),
    "ib_sign": FreeParameter("ib_sign", -2.0, -0.2, printed=None, start=-1.0),
    "spindle_weight": FreeParameter("spindle_weight", 0.1, 1.5, printed=0.6),
}


@dataclass(frozen=True)
class CalibrationSettings:
    """What the calibration fits, and its sizes.

    Attributes:
        params: the parameters to fit, keys of :data:`SPACE`.
        generations: CMA-ES generations.
        population: candidates per generation (``None``: CMA-ES's 4 + 3 ln n).
        sigma: the initial step, a fraction of each range.
        grid: Figure 4's grid per axis, per candidate.
        fig3_runs: runs per mu of Figure 3, per candidate.
        revolutions: length of every run, CPG periods.
        dt: the step (s).
        seed: seed of CMA-ES and of the runs' phases.
    """

    params: tuple[str, ...] = tuple(SPACE)
    generations: int = 12
    population: int | None = None
    sigma: float = 0.25
    grid: int = 4
    fig3_runs: int = 2
    revolutions: float = 100.0
    dt: float = 0.01
    seed: int = 0

    def __post_init__(self) -> None:
        if unknown := [n for n in self.params if n not in SPACE]:
            raise ValueError(f"unknown parameter(s) {unknown}; choose from {', '.join(SPACE)}")


@dataclass
class CalibrationStudy:
    """A calibration's result: CMA-ES's (:class:`~neurobody.calibration.CalibrationResult`), the
    objective's terms at the start, and the wall time (s)."""

    result: CalibrationResult
    start_terms: dict[str, float]
    wall_s: float

    def summary(self, settings: dict[str, Any]) -> dict[str, Any]:
        """The recipe's ``summary.json``: the parameters found, their terms and objective, the
        start's terms, the departures, ``settings`` (the command line) and the wall time."""
        r = self.result
        return {
            "parameters": r.parameters,
            "terms": r.terms,
            "objective": r.objective,
            "start_terms": self.start_terms,
            "departures": r.departures,
            "settings": settings,
            "wall_s": self.wall_s,
        }


def calibration_study(
    settings: CalibrationSettings,
    simulator: dict[str, Any],
    workers: Workers,
    out: Path,
    report: Callable[[str], None] | None = None,
) -> CalibrationStudy:
    """CMA-ES on the paper's objective with the ``simulator`` options, each generation one batch
    (split over ``workers`` when they use Ray); writes ``out / "calibration.json"`` and
    ``out / "calibration_history.png"``; ``report`` gets a line per generation."""
    s = settings
    evaluate = paper_objective(
        massspring_circuit,
        PaperConfig(dt=s.dt),
        list(s.params),
        grid=s.grid,
        fig3_runs=s.fig3_runs,
        revolutions=s.revolutions,
        seed=s.seed,
        simulator=simulator,
    )
    start = time.perf_counter()

    def progress(g: int, best: float) -> None:
        if report is not None:
            report(
                f"generation {g + 1}/{s.generations}: best objective {best:.4f} ({time.perf_counter() - start:.0f} s)"
            )

    params = [SPACE[n] for n in s.params]
    if workers.uses_ray:
        evaluate = split_evaluate(evaluate, workers)
    with ray_session(workers):
        result = calibrate(
            evaluate,
            params,
            DEFAULT_WEIGHTS,
            generations=s.generations,
            population=s.population,
            sigma=s.sigma,
            seed=s.seed,
            progress=progress,
        )
        # the working configuration's terms, for comparison (one more batch)
        start_terms = {k: float(v[0]) for k, v in evaluate(torch.tensor([[p.initial for p in params]])).items()}
    result.save(out / "calibration.json")
    plot_calibration_history(result.history, s.params, out / "calibration_history.png")
    return CalibrationStudy(result, start_terms, time.perf_counter() - start)
