"""The Darwinian comparison's numbers: per system (an island of bodies is one system) the best E
of its stable visits, the body-time to its first stable sample with E at the threshold, the time in
region A (mass-spring) or the distinct gaits (robots); each variant against the single lineage
with bootstrap intervals over systems and permutation p-values
(:func:`~neurobody.analysis.bootstrap.compare_groups`)."""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

import numpy as np
from tensordict import TensorDict

from ...analysis.bootstrap import compare_groups
from ...analysis.robot_stats import robot_visits
from ...analysis.search_comparison import first_reach, gait_count
from ...analysis.visits import region_index
from ...blocks.constants import EPS_STABLE

__all__ = ["METRICS", "arm_metrics", "best_curves", "cma_metrics", "compare_arms", "statistics_table"]

#: the metrics of each body: name -> what it is (the table's row label)
METRICS = {
    "massspring": {
        "best_E": "best E in a stable visit",
        "reach_s": "body-time to E >= threshold (s; never: the budget)",
        "reached": "fraction of systems that reached the threshold",
        "time_in_A": "fraction of body-time stable in region A",
    },
    "robot": {
        "best_E": "best E in a stable visit",
        "reach_s": "body-time to E >= threshold (s; never: the budget)",
        "reached": "fraction of systems that reached the threshold",
        "gaits": "distinct gaits (visits with E >= good)",
    },
}


def _rows(records: TensorDict, key: tuple[str, str]) -> np.ndarray:
    return records[key][..., 0].numpy()


def arm_metrics(
    records: TensorDict,
    bodies: int,
    threshold: float,
    budget: float,
    robot_limbs: tuple[int, ...] | None = None,
    period: float = 0.0,
    good: float = 0.5,
    gait_radius: float = 0.5,
) -> list[dict[str, float]]:
    """Each system's metrics (:data:`METRICS`) from an arm's records ``[systems * bodies, T]``:
    a system's ``bodies`` rows run at once, so its body-time at sample time ``t`` is ``bodies t``;
    with ``robot_limbs`` (a robot's limbs' first muscles and its CPG ``period``) the distinct
    gaits of its visits of at least a period with E >= ``good``, else the time in region A."""
    t = records["time"][0].numpy()
    mu, e = _rows(records, ("controller", "mu")), _rows(records, ("performance", "E"))
    stable = mu < EPS_STABLE
    scored = np.where(stable, e, -np.inf)
    dt = float(t[1] - t[0])
    visits = robot_visits(records, robot_limbs, period) if robot_limbs is not None else None
    if visits is None:
        in_a = (region_index(records["phase", "phi"]).numpy() == 0) & stable
    out = []
    for k in range(records.batch_size[0] // bodies):
        rows = slice(k * bodies, (k + 1) * bodies)
        best = float(scored[rows].max())
        hits = [first_reach(t, s, threshold) for s in scored[rows]]
        hit = min((h for h in hits if h is not None), default=None)
        m = {
            "best_E": best if math.isfinite(best) else 0.0,
            "reach_s": budget if hit is None else bodies * hit,
            "reached": float(hit is not None),
        }
        if visits is None:
            m["time_in_A"] = float(in_a[rows].sum() * dt / budget)
        else:
            points = [v.phi for b in range(k * bodies, (k + 1) * bodies) for v in visits[b] if v.max_e >= good]
            m["gaits"] = float(gait_count(points, gait_radius)[0])
        out.append(m)
    return out


def best_curves(records: TensorDict, bodies: int) -> tuple[np.ndarray, np.ndarray]:
    """Each system's best E so far in its stable visits ``[systems, T]`` (0 before its first) and
    the body-times ``[T]`` of the samples."""
    t = records["time"][0].numpy()
    scored = np.where(_rows(records, ("controller", "mu")) < EPS_STABLE, _rows(records, ("performance", "E")), 0.0)
    per_system = scored.reshape(-1, bodies, len(t)).max(axis=1)
    return np.maximum.accumulate(per_system, axis=1), bodies * t


def cma_metrics(search, threshold: float, budget: float, good: float, gait_radius: float) -> list[dict[str, float]]:
    """The metrics of each CMA-ES run (:class:`~neurobody.experiments.evolution.EvolutionSearch`):
    its best episode E, the simulated time to an episode at the threshold, and the distinct gaits
    among its episodes with E >= ``good``."""
    out = []
    for r in range(search.e.shape[0]):
        e = np.nan_to_num(search.e[r], nan=-np.inf)
        hit = first_reach(search.times, e, threshold)
        out.append(
            {
                "best_E": float(max(e.max(), 0.0)),
                "reach_s": budget if hit is None else hit,
                "reached": float(hit is not None),
                "gaits": float(gait_count([tuple(p) for p in search.limbs[r][e >= good]], gait_radius)[0]),
            }
        )
    return out


def compare_arms(metrics: dict[str, list[dict[str, float]]], seed: int = 0) -> dict[str, dict[str, Any]]:
    """Every arm against ``single`` on every metric: the values and their difference (arm - single)
    with bootstrap intervals over systems, and the permutation p-value."""
    names = list(metrics["single"][0])
    out: dict[str, dict[str, Any]] = {}
    for arm, systems in metrics.items():
        if arm == "single":
            continue
        out[arm] = {}
        for name in names:
            a = [m[name] for m in metrics["single"]]
            b = [m[name] for m in systems]
            out[arm][name] = asdict(compare_groups(a, b, seed=seed))
    return out


def _interval(d: dict[str, float], digits: int) -> str:
    return f"{d['value']:.{digits}f} [{d['low']:.{digits}f}, {d['high']:.{digits}f}]"


def statistics_table(comparison: dict[str, dict[str, Any]], body: str, scale: str) -> str:
    """The comparison as a Markdown table: per variant and metric the single lineage's value, the
    variant's, the difference, each with its 95% bootstrap interval over systems, and the p-value."""
    labels = METRICS["robot" if body != "massspring" else "massspring"]
    lines = [
        f"**{body}** ({scale})",
        "",
        "| arm | metric | single lineage | arm | arm - single | p |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for arm, per in comparison.items():
        for name, c in per.items():
            digits = 0 if name == "reach_s" else 3
            cells = (_interval(c[k], digits) for k in ("a", "b", "difference"))
            lines.append(f"| {arm} | {labels[name]} | " + " | ".join(cells) + f" | {c['p_value']:.4f} |")
    return "\n".join(lines) + "\n"
