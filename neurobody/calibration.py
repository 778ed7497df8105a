"""Fit a circuit's free parameters to published numbers, one batch per generation (CMA-ES).

The paper leaves many parameters open or gives them only as "chosen after preliminary
experiments". :func:`calibrate` fits such parameters with the covariance matrix adaptation
evolution strategy of the well-kept ``cmaes`` package (we would not write a better one): each
generation's candidates are handed to ``evaluate`` together, so a caller that sets them as
per-batch parameters of one circuit pays one batched run per generation. ``evaluate`` returns
named objective terms per candidate; the fit minimises their weighted sum and reports every
term, the parameters found, which of them leave the printed value, and the sensitivity of each
term to each parameter.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

__all__ = ["FreeParameter", "CalibrationResult", "calibrate", "sensitivity"]

#: ``evaluate(values [P, n]) -> {term: [P]}``: the objective terms of ``P`` candidates.
Evaluate = Callable[[Tensor], Mapping[str, Tensor]]


@dataclass(frozen=True)
class FreeParameter:
    """A parameter the fit may move within ``[low, high]``.

    Attributes:
        name: its name (as the caller's ``evaluate`` reads it).
        low, high: the bounds (``low < high``).
        printed: the paper's value, if it prints one (a fitted value away from it is a departure).
        start: where the search starts (default: ``printed`` if given, else the middle).
    """

    name: str
    low: float
    high: float
    printed: float | None = None
    start: float | None = None

    def __post_init__(self) -> None:
        if not self.low < self.high:
            raise ValueError(f"parameter {self.name!r}: need low < high, got [{self.low}, {self.high}]")
        for what, v in (("printed", self.printed), ("start", self.start)):
            if v is not None and not self.low <= v <= self.high:
                raise ValueError(f"parameter {self.name!r}: {what} {v} outside [{self.low}, {self.high}]")

    @property
    def initial(self) -> float:
        if self.start is not None:
            return self.start
        return self.printed if self.printed is not None else 0.5 * (self.low + self.high)


@dataclass
class CalibrationResult:
    """The outcome of :func:`calibrate` (JSON round trip with :meth:`save` / :meth:`load`).

    Attributes:
        parameters: the best candidate's values by name.
        terms: its objective terms by name; ``objective`` their weighted sum.
        weights: the weight of each term.
        departures: the fitted parameters that leave the printed value (by more than 1% of
            their range), with both values.
        history: per generation, the best and mean objective.
        evaluations: how many candidates were evaluated.
        sensitivity: per parameter, per term (and ``"objective"``), the change of the term per
            unit of the parameter's range around the best candidate (central differences).
    """

    parameters: dict[str, float]
    terms: dict[str, float]
    objective: float
    weights: dict[str, float]
    departures: dict[str, dict[str, float]]
    history: list[dict[str, float]] = field(default_factory=list)
    evaluations: int = 0
    sensitivity: dict[str, dict[str, float]] = field(default_factory=dict)

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(asdict(self), indent=1))

    @classmethod
    def load(cls, path: str | Path) -> CalibrationResult:
        return cls(**json.loads(Path(path).read_text()))


def _objective(terms: Mapping[str, Tensor], weights: Mapping[str, float]) -> Tensor:
    missing = set(weights) - set(terms)
    if missing:
        raise KeyError(f"evaluate returned no term(s) {sorted(missing)}; it returned {sorted(terms)}")
    total = sum(weights[k] * torch.as_tensor(terms[k], dtype=torch.float64) for k in weights)
    # a candidate that failed (NaN) is the worst, not a silent optimum
    return torch.nan_to_num(total, nan=math.inf)


def _values(params: Sequence[FreeParameter], unit: np.ndarray) -> Tensor:
    low = np.array([p.low for p in params])
    high = np.array([p.high for p in params])
    return torch.as_tensor(low + np.clip(unit, 0.0, 1.0) * (high - low), dtype=torch.float64)


def sensitivity(
    evaluate: Evaluate,
    params: Sequence[FreeParameter],
    best: Mapping[str, float],
    weights: Mapping[str, float],
    step: float = 0.05,
) -> dict[str, dict[str, float]]:
    """The change of each term (and of the weighted objective) per unit of each parameter's range
    around ``best``, by central differences of ``step`` of the range, all ``2 n`` candidates in one
    call of ``evaluate`` (a step is shortened at a bound)."""
    n = len(params)
    centre = np.array([(best[p.name] - p.low) / (p.high - p.low) for p in params])
    unit = np.repeat(centre[None], 2 * n, axis=0)
    h = np.empty(n)
    for i in range(n):
        lo, hi = max(centre[i] - step, 0.0), min(centre[i] + step, 1.0)
        unit[2 * i, i], unit[2 * i + 1, i] = hi, lo
        h[i] = hi - lo
    terms = {k: torch.as_tensor(v, dtype=torch.float64) for k, v in evaluate(_values(params, unit)).items()}
    terms["objective"] = _objective(terms, weights)
    return {
        p.name: {k: float((v[2 * i] - v[2 * i + 1]) / h[i]) if h[i] > 0 else 0.0 for k, v in terms.items()}
        for i, p in enumerate(params)
    }


def calibrate(
    evaluate: Evaluate,
    params: Sequence[FreeParameter],
    weights: Mapping[str, float],
    generations: int = 20,
    population: int | None = None,
    sigma: float = 0.25,
    seed: int = 0,
    with_sensitivity: bool = True,
    progress: Callable[[int, float], None] | None = None,
) -> CalibrationResult:
    """Minimise ``sum_k weights[k] * term_k`` over ``params`` with CMA-ES.

    The search runs in the unit cube of the parameters' bounds, so ``sigma`` is a fraction of
    each range. Each generation calls ``evaluate`` once with all its candidates ``[P, n]`` (in
    the order of ``params``), which returns the terms ``{name: [P]}``; NaN terms count as the
    worst. The best candidate ever evaluated is returned.

    Args:
        evaluate: the batched evaluation.
        params: the free parameters.
        weights: the weight of each term of the objective (terms not named are reported, not
            minimised).
        generations: how many generations.
        population: candidates per generation (default: CMA-ES's ``4 + 3 ln n``).
        sigma: the initial step, a fraction of each range.
        seed: the seed of CMA-ES's sampling.
        with_sensitivity: also measure :func:`sensitivity` at the end (one more call).
        progress: called with ``(generation, best objective so far)`` after each generation.
    """
    from cmaes import CMA

    if not params:
        raise ValueError("calibrate needs at least one free parameter")
    names = [p.name for p in params]
    if len(set(names)) != len(names):
        raise ValueError(f"parameter names must be unique, got {names}")
    if generations < 1:
        raise ValueError(f"generations must be >= 1, got {generations}")
    mean = np.array([(p.initial - p.low) / (p.high - p.low) for p in params])
    bounds = np.tile([0.0, 1.0], (len(params), 1))
    # cmaes needs two dimensions; a one-parameter fit carries a dummy coordinate
    dummy = len(params) == 1
    opt = CMA(
        mean=np.append(mean, 0.5) if dummy else mean,
        sigma=sigma,
        bounds=np.vstack([bounds, [0.0, 1.0]]) if dummy else bounds,
        seed=seed,
        population_size=population,
    )
    best_obj, best_unit, best_terms = math.inf, mean, {}
    history, evaluations = [], 0
    for g in range(generations):
        asks = np.array([opt.ask() for _ in range(opt.population_size)])
        unit = asks[:, : len(params)]
        terms = {k: torch.as_tensor(v, dtype=torch.float64) for k, v in evaluate(_values(params, unit)).items()}
        obj = _objective(terms, weights)
        evaluations += len(unit)
        opt.tell([(x, float(o) if math.isfinite(float(o)) else 1e30) for x, o in zip(asks, obj, strict=True)])
        i = int(torch.argmin(obj))
        if float(obj[i]) < best_obj:
            best_obj, best_unit = float(obj[i]), unit[i].copy()
            best_terms = {k: float(v[i]) for k, v in terms.items()}
        finite = obj[torch.isfinite(obj)]
        history.append({"best": best_obj, "mean": float(finite.mean()) if len(finite) else math.inf})
        if progress is not None:
            progress(g, best_obj)
    best = dict(zip(names, _values(params, best_unit[None])[0].tolist(), strict=True))
    departures = {
        p.name: {"printed": p.printed, "fitted": best[p.name]}
        for p in params
        if p.printed is not None and abs(best[p.name] - p.printed) > 0.01 * (p.high - p.low)
    }
    return CalibrationResult(
        parameters=best,
        terms=best_terms,
        objective=best_obj,
        weights=dict(weights),
        departures=departures,
        history=history,
        evaluations=evaluations,
        sensitivity=sensitivity(evaluate, params, best, weights) if with_sensitivity else {},
    )
