"""Confidence intervals and a test over independently seeded systems: the percentile bootstrap
over systems and a permutation test of the difference between two kinds of system (basic
against learning, sections 4.5-4.6).

Every statistic here is a ratio of sums over the systems of a group, ``sum(num) / sum(den)``:
with ``den = 1`` it is a mean per system (the fraction of systems that found E > 0.6), otherwise
a pooled fraction (of visits, of samples). The systems are the independent units, so resamples
and permutations draw systems, never visits: one system's visits depend on one another.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LEVEL", "Comparison", "Interval", "bootstrap_interval", "bootstrap_sums", "compare_groups"]

#: The confidence level of the intervals.
LEVEL = 0.95
#: Bootstrap resamples and permutations (a p-value's resolution is 1 / (permutations + 1)).
RESAMPLES = PERMUTATIONS = 10_000


@dataclass(frozen=True)
class Interval:
    """A statistic and its percentile-bootstrap interval ``[low, high]`` (NaN where undefined)."""

    value: float
    low: float
    high: float


@dataclass(frozen=True)
class Comparison:
    """A statistic of two groups ``a`` and ``b``, the difference ``b - a`` (each with its
    bootstrap interval) and the two-sided permutation p-value of that difference."""

    a: Interval
    b: Interval
    difference: Interval
    p_value: float


def _pair(num, den) -> tuple[np.ndarray, np.ndarray]:
    n = np.asarray(num, dtype=np.float64)
    d = np.ones_like(n) if den is None else np.asarray(den, dtype=np.float64)
    if n.ndim != 1 or n.shape != d.shape or len(n) == 0:
        raise ValueError(f"num and den must be 1-D with one value per system, got shapes {n.shape} and {d.shape}")
    if not (np.isfinite(n).all() and np.isfinite(d).all()) or (d < 0).any():
        raise ValueError("num must be finite and den finite and >= 0")
    return n, d


def _check(level: float, count: int, what: str) -> None:
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level}")
    if count < 1:
        raise ValueError(f"{what} must be >= 1, got {count}")


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """``sum(num) / sum(den)`` over the last axis; NaN where the denominator sums to 0."""
    top, bottom = num.sum(axis=-1), den.sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(bottom > 0, top / np.where(bottom > 0, bottom, 1.0), np.nan)


def _percentiles(samples: np.ndarray, level: float) -> tuple[np.ndarray, np.ndarray]:
    tail = 50 * (1 - level)
    if np.isnan(samples).all():
        nan = np.full(samples.shape[1:], np.nan)
        return nan, nan
    low, high = np.nanpercentile(samples, [tail, 100 - tail], axis=0)
    return low, high


def _resampled(num: np.ndarray, den: np.ndarray, resamples: int, rng: np.random.Generator) -> np.ndarray:
    pick = rng.integers(0, len(num), size=(resamples, len(num)))
    return _ratio(num[pick], den[pick])


def bootstrap_interval(num, den=None, level: float = LEVEL, resamples: int = RESAMPLES, seed: int = 0) -> Interval:
    """``sum(num) / sum(den)`` over systems (``den = None``: the mean of ``num``) with its
    percentile-bootstrap interval, the systems resampled with replacement.

    Raises:
        ValueError: ``num`` and ``den`` not 1-D of one equal length, not finite, ``den < 0``, or a
            level outside (0, 1).
    """
    n, d = _pair(num, den)
    _check(level, resamples, "resamples")
    low, high = _percentiles(_resampled(n, d, resamples, np.random.default_rng(seed)), level)
    return Interval(float(_ratio(n, d)), float(low), float(high))


def bootstrap_sums(
    per_system, level: float = LEVEL, resamples: int = RESAMPLES, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A histogram summed over systems (``per_system [S, K]``, e.g. each system's visit counts per
    performance bin) and each bin's percentile-bootstrap interval: ``(total, low, high)``, each
    ``[K]``. All bins of a resample share its draw of systems."""
    h = np.asarray(per_system, dtype=np.float64)
    if h.ndim != 2 or h.shape[0] == 0 or not np.isfinite(h).all():
        raise ValueError(f"per_system must be a finite [systems, bins] array, got shape {h.shape}")
    _check(level, resamples, "resamples")
    pick = np.random.default_rng(seed).integers(0, h.shape[0], size=(resamples, h.shape[0]))
    low, high = _percentiles(h[pick].sum(axis=1), level)
    return h.sum(axis=0), low, high


def compare_groups(
    num_a,
    num_b,
    den_a=None,
    den_b=None,
    level: float = LEVEL,
    resamples: int = RESAMPLES,
    permutations: int = PERMUTATIONS,
    seed: int = 0,
) -> Comparison:
    """``sum(num) / sum(den)`` in groups ``a`` and ``b`` and their difference ``b - a``, each with
    its bootstrap interval (each group resampled on its own), and the permutation p-value: the
    fraction of random relabellings of the pooled systems into groups of the same sizes whose
    difference is at least as large in magnitude, ``(1 + hits) / (1 + permutations)``."""
    na, da = _pair(num_a, den_a)
    nb, db = _pair(num_b, den_b)
    _check(level, resamples, "resamples")
    _check(level, permutations, "permutations")
    rng = np.random.default_rng(seed)
    ra, rb = _resampled(na, da, resamples, rng), _resampled(nb, db, resamples, rng)
    a, b = float(_ratio(na, da)), float(_ratio(nb, db))
    observed = b - a
    num, den = np.concatenate([na, nb]), np.concatenate([da, db])
    order = np.argsort(rng.random((permutations, len(num))), axis=1)
    first, second = order[:, : len(na)], order[:, len(na) :]
    shuffled = _ratio(num[second], den[second]) - _ratio(num[first], den[first])
    # a tolerance, so that relabellings tied with the observed difference count as hits
    hits = int((np.abs(shuffled) >= abs(observed) - 1e-12).sum()) if np.isfinite(observed) else permutations
    (la, ha), (lb, hb), (ld, hd) = (_percentiles(s, level) for s in (ra, rb, rb - ra))
    return Comparison(
        a=Interval(a, float(la), float(ha)),
        b=Interval(b, float(lb), float(hb)),
        difference=Interval(observed, float(ld), float(hd)),
        p_value=(1 + hits) / (1 + permutations),
    )
