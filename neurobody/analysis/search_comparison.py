"""The comparison of two searches at equal simulated time (the evolutionary baseline against the
exploration, :mod:`~neurobody.experiments.evolution`; Shim & Husbands 2015, section 5): per run
(a CMA-ES seed, an exploring system) the best E, the simulated time to reach each threshold, and
the distinct gaits found (limb phase patterns clustered on the torus)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from .locomotion import LimbVisit
from .phase_space import cluster_points

__all__ = ["first_reach", "gait_count", "performance_in_visits", "search_summary"]


def performance_in_visits(records: TensorDict, visits: list[list[LimbVisit]] | None) -> tuple[np.ndarray, np.ndarray]:
    """Each system's performance at an exploration's sample times ``[B, T]``, only inside its
    ``visits`` (else everywhere; elsewhere -inf), and the times ``[T]``."""
    r = records
    e = r["performance", "E"][..., 0].numpy().copy()
    if visits is not None:
        keep = np.zeros_like(e, dtype=bool)
        for v in (v for vs in visits for v in vs):
            keep[v.system, v.start_index : v.stop_index] = True
        e[~keep] = -np.inf
    return e, r["time"][0].numpy()


def first_reach(times: np.ndarray, values: np.ndarray, threshold: float) -> float | None:
    """The first of ``times`` at which ``values`` reach ``threshold`` (``None``: never)."""
    hit = np.flatnonzero(values >= threshold)
    return float(times[hit[0]]) if len(hit) else None


def gait_count(points: Sequence[Sequence[float]], radius: float) -> tuple[int, list[dict]]:
    """The distinct gaits among limb phase patterns ``points``: clusters on the torus of radius
    ``radius`` (rad, :func:`~neurobody.analysis.phase_space.cluster_points`), and each one's centre
    and count."""
    if not len(points):
        return 0, []
    clusters = cluster_points(torch.as_tensor(np.asarray(points), dtype=torch.float64), radius)
    return len(clusters), [{"center": c["center"], "count": c["count"]} for c in clusters]


def search_summary(
    per_run_times: list[np.ndarray],
    per_run_values: list[np.ndarray],
    gaits: list[tuple[int, Sequence[float]]],
    best_gaits: list[Sequence[float] | None],
    thresholds: Sequence[float],
    gait_radius: float,
) -> dict[str, Any]:
    """The best E, the time to reach each of ``thresholds``, and the gaits of one search's runs:
    the good ones (``gaits``: run, limb phases) and each run's best one, gaits closer than
    ``gait_radius`` (rad) counted as one."""
    runs = len(best_gaits)
    best = [float(np.max(v)) if len(v) and np.isfinite(np.max(v)) else None for v in per_run_values]
    reach = {}
    for th in thresholds:
        times = [first_reach(t, v, th) for t, v in zip(per_run_times, per_run_values, strict=True)]
        # the median over all runs, a run that never reached counting as later than any
        median = float(np.median([math.inf if x is None else x for x in times]))
        reach[f"{th:g}"] = {
            "times_s": times,
            "reached": sum(x is not None for x in times),
            "median_s": median if math.isfinite(median) else None,
        }
    count, clusters = gait_count([p for _, p in gaits], gait_radius)
    per_run = [gait_count([p for r, p in gaits if r == k], gait_radius)[0] for k in range(runs)]
    # a run that measured nothing (an exploring system without a stable visit) reached E = 0
    reached = [0.0 if b is None else b for b in best]
    distinct_best, best_clusters = gait_count([g for g in best_gaits if g is not None], gait_radius)
    return {
        "runs": runs,
        "best_E": best,
        "best_E_median": float(np.median(reached)),
        "best_E_max": max(reached),
        "time_to_reach": reach,
        "gaits": {"distinct": count, "per_run": per_run, "candidates": len(gaits), "clusters": clusters},
        "best_gaits": {"distinct": distinct_best, "clusters": best_clusters},
    }
