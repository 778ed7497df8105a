"""Verdicts from intervals: a claim is *supported* only where the interval of its difference
excludes 0 in the paper's direction and its permutation test gives p < :data:`ALPHA`, *reversed*
where both hold the other way, and otherwise *not shown*; a property every system must have is
judged from the share of systems that have it. Requiring the test as well as the interval keeps a
bootstrap over very few systems, whose interval can collapse to a point, from giving a verdict.

The units are systems (independently seeded), as in :mod:`neurobody.analysis.bootstrap`: one
system's visits depend on one another, so resamples and permutations draw systems.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from statistics import NormalDist
from typing import Any

import numpy as np

from .bootstrap import LEVEL, PERMUTATIONS, Comparison, Interval, bootstrap_interval, compare_groups

__all__ = [
    "ALPHA",
    "VERDICTS",
    "Measure",
    "Share",
    "combine",
    "compare_measure",
    "paired_measure",
    "rank_orders",
    "share_of_systems",
    "sign_flip_p",
    "verdict",
    "wilson_interval",
]

#: The three verdicts, in the order of :func:`combine`'s precedence after "reversed".
VERDICTS = ("supported", "reversed", "not shown")
#: The largest permutation p of a verdict other than "not shown".
ALPHA = 0.05


def verdict(difference: Interval, direction: int = 1, p_value: float | None = None, alpha: float = ALPHA) -> str:
    """``"supported"`` when ``difference``'s interval excludes 0 in ``direction`` (+1: the paper
    says it is positive, -1: negative) and ``p_value`` (where given) is below ``alpha``,
    ``"reversed"`` when both hold the other way, else ``"not shown"`` (an undefined interval
    included)."""
    if direction not in (1, -1):
        raise ValueError(f"direction must be +1 or -1, got {direction}")
    low, high = direction * difference.low, direction * difference.high
    low, high = min(low, high), max(low, high)
    if not (math.isfinite(low) and math.isfinite(high)) or (p_value is not None and not p_value < alpha):
        return "not shown"
    if low > 0:
        return "supported"
    if high < 0:
        return "reversed"
    return "not shown"


def combine(verdicts: Sequence[str]) -> str:
    """A claim made of parts: ``"reversed"`` if any part is reversed, ``"supported"`` if every part
    is, else ``"not shown"``."""
    if not verdicts:
        raise ValueError("combine needs at least one verdict")
    unknown = set(verdicts) - set(VERDICTS)
    if unknown:
        raise ValueError(f"unknown verdicts {sorted(unknown)}; known: {VERDICTS}")
    if "reversed" in verdicts:
        return "reversed"
    return "supported" if all(v == "supported" for v in verdicts) else "not shown"


def _interval_json(i: Interval) -> dict[str, float]:
    return {"value": i.value, "low": i.low, "high": i.high}


@dataclass(frozen=True)
class Measure:
    """A statistic of the basic (``a``) and learning (``b``) systems, the difference ``b - a``
    with its interval and permutation p, and the verdict in the paper's ``direction``."""

    name: str
    comparison: Comparison
    direction: int
    verdict: str

    def to_json(self) -> dict[str, Any]:
        c = self.comparison
        return {
            "basic": _interval_json(c.a),
            "learning": _interval_json(c.b),
            "difference": _interval_json(c.difference),
            "p_value": c.p_value,
            "direction": self.direction,
            "verdict": self.verdict,
        }

    def line(self, digits: int = 3) -> str:
        """``learning X [lo, hi] vs basic Y [lo, hi]; diff D [lo, hi], p = P`` for tables."""
        c, f = self.comparison, f".{digits}f"

        def show(i: Interval) -> str:
            return f"{i.value:{f}} [{i.low:{f}}, {i.high:{f}}]"

        return f"learning {show(c.b)} vs basic {show(c.a)}; difference {show(c.difference)}, p = {c.p_value:.4f}"


def compare_measure(
    name: str,
    basic,
    learning,
    basic_den=None,
    learning_den=None,
    direction: int = 1,
    level: float = LEVEL,
    seed: int = 0,
) -> Measure:
    """:func:`~neurobody.analysis.bootstrap.compare_groups` of one statistic over the basic and the
    learning systems (``sum(num) / sum(den)`` per group; ``den = None``: the mean per system) and
    its :func:`verdict`."""
    c = compare_groups(basic, learning, basic_den, learning_den, level=level, seed=seed)
    return Measure(name, c, direction, verdict(c.difference, direction, c.p_value))


@dataclass(frozen=True)
class Share:
    """How many of ``n`` systems have a property, the share with its Wilson interval, and the
    verdict: ``"supported"`` only when every system has it."""

    name: str
    count: int
    n: int
    interval: Interval

    @property
    def verdict(self) -> str:
        return "supported" if self.count == self.n else "not shown"

    def to_json(self) -> dict[str, Any]:
        return {"count": self.count, "systems": self.n, "share": _interval_json(self.interval), "verdict": self.verdict}

    def line(self) -> str:
        i = self.interval
        return f"{self.count} of {self.n} systems ({i.value:.2f} [{i.low:.2f}, {i.high:.2f}])"


def wilson_interval(count: int, n: int, level: float = LEVEL) -> Interval:
    """The share ``count / n`` with its Wilson score interval (exact enough at the ends, where a
    bootstrap of 0 or n successes collapses to a point).

    Raises:
        ValueError: ``n < 1``, ``count`` outside ``[0, n]`` or a level outside (0, 1).
    """
    if n < 1 or not 0 <= count <= n:
        raise ValueError(f"need 0 <= count <= n and n >= 1, got count {count}, n {n}")
    if not 0 < level < 1:
        raise ValueError(f"level must be in (0, 1), got {level}")
    z = NormalDist().inv_cdf(0.5 + level / 2)
    p = count / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return Interval(p, max(0.0, centre - half), min(1.0, centre + half))


def share_of_systems(name: str, has: Sequence[bool], level: float = LEVEL) -> Share:
    """:class:`Share` of the systems for which ``has`` is true."""
    flags = [bool(h) for h in has]
    return Share(name, sum(flags), len(flags), wilson_interval(sum(flags), len(flags), level))


def sign_flip_p(differences, permutations: int = PERMUTATIONS, seed: int = 0) -> float:
    """The two-sided sign-flip permutation p of paired differences' mean: the fraction of random
    sign flips of the units whose mean is at least as large in magnitude, ``(1 + hits) / (1 +
    permutations)``."""
    d = np.asarray(differences, dtype=np.float64)
    if d.ndim != 1 or len(d) == 0 or not np.isfinite(d).all():
        raise ValueError(f"differences must be a finite 1-D array with one value per unit, got shape {d.shape}")
    signs = np.random.default_rng(seed).choice((-1.0, 1.0), size=(permutations, len(d)))
    observed = abs(d.mean())
    hits = int((np.abs((signs * d).mean(axis=1)) >= observed - 1e-12).sum())
    return (1 + hits) / (1 + permutations)


def paired_measure(name: str, differences, direction: int = 1, level: float = LEVEL, seed: int = 0) -> dict[str, Any]:
    """The mean of per-unit paired differences (e.g. within a system, A's visits minus B's; or
    within a Figure 8 seed, the natural path minus the direct one) with its bootstrap interval
    over the units, its sign-flip permutation p (:func:`sign_flip_p`) and the :func:`verdict`."""
    d = np.asarray(differences, dtype=np.float64)
    i = bootstrap_interval(d, level=level, seed=seed)
    p = sign_flip_p(d, seed=seed)
    return {"name": name, "mean_difference": _interval_json(i), "p_value": p, "verdict": verdict(i, direction, p)}


def rank_orders(counts: Sequence[Sequence[float]], labels: Sequence[str] = ("A", "B", "C", "D")) -> dict[str, int]:
    """How many systems have each rank order of their per-region values (``counts [S, K]``),
    written ``"A>B>C>D"`` (ties as ``=``, in label order), most frequent first."""
    orders = Counter()
    for row in counts:
        pairs = sorted(zip(row, labels, strict=True), key=lambda p: (-p[0], labels.index(p[1])))
        text = pairs[0][1]
        for (v0, _), (v1, lab) in zip(pairs, pairs[1:], strict=False):
            text += ("=" if v1 == v0 else ">") + lab
        orders[text] += 1
    return dict(orders.most_common())
