"""Locomotion analysis of the robots' explorations (sections 4.5-4.6, Figures 11-16).

A robot has several limbs, each driven by one or more antagonistic muscle pairs, and each muscle
by its own CPG. As in Figure 11 the behaviour is summarised by the phase differences between the
limbs: a limb's phase is the phase of the CPG of its first muscle, so the phase differences
``phi_1j`` of limb ``j`` against limb 1 are columns of the phase monitor's ``phi`` (the phases of
CPGs 2..n against CPG 1, section 4.1).

A *visit* is a maximal stretch of samples in the stable regime (``mu < 0.001``), as for the
mass-spring (:mod:`neurobody.analysis.visits`); a robot's visit keeps every limb phase difference
(two for the three-fin swimmer, three for the quadruped) instead of a region of the phase torus.

Over a batch of seeds, :func:`seed_statistics` gives Figure 11's histograms with bootstrap
intervals over systems and measures the paper's claim that learning finds E > 0.6 more often;
:func:`stall_diagnosis` measures what holds a system between the stable regime and exploration:
the ripple of E within a stroke, E against E_d, and the time mu spends in each regime.

The path of a swimming or walking body sways within each stroke, so its length is measured on
the centre of mass sampled once per CPG period: ``straightness = net displacement / path length``
is 1 for a straight line and near 0 for a body circling on the spot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from ..blocks.constants import EPS_STABLE
from .bootstrap import Comparison, Interval, bootstrap_sums, compare_groups
from .phase_space import circular_mean, wrap
from .visits import as_signal, performance_histograms, sampling_interval, stable_stretches

__all__ = [
    "HIGH_E",
    "LOW_E",
    "STALL_BAND",
    "LimbVisit",
    "PathMetrics",
    "limb_columns",
    "limb_phases",
    "limb_visits",
    "path_metrics",
    "performance_bins",
    "seed_statistics",
    "stall_diagnosis",
]

#: Figure 11's thresholds: E < LOW_E is very poor (black), E > HIGH_E high performing (red).
LOW_E, HIGH_E = 0.2, 0.6
#: The upper edge of the stall band of mu, ``eps <= mu < STALL_BAND``: chaotic by eq (8)'s
#: threshold, so no learning and no visit, yet z within 0.016 of its stable value.
STALL_BAND = 0.05


@dataclass(frozen=True)
class LimbVisit:
    """One stay of one system in the stable regime, with its limb phase differences (Figure 11).

    Attributes:
        system: the batch index of the system.
        start: the time of its first stable sample (s).
        duration: its length (s), the number of its samples times the sampling interval.
        max_e: the highest performance E reached in it (Figure 11's histograms bin this).
        mean_e: its mean performance.
        time_at_max: the time of the sample of highest performance (s; Figure 12's time course).
        phi_at_max: the limb phase differences ``(phi_12, phi_13, ...)`` at that sample (rad).
        phi: their circular means over the visit (rad).
        open: ``True`` when the record's start or end cuts it.
        start_index, stop_index: its samples ``[start_index, stop_index)``.
    """

    system: int
    start: float
    duration: float
    max_e: float
    mean_e: float
    time_at_max: float
    phi_at_max: tuple[float, ...]
    phi: tuple[float, ...]
    open: bool
    start_index: int
    stop_index: int


@dataclass(frozen=True)
class PathMetrics:
    """How far and how straight a body went (Figures 13 and 16: "close to a straight line").

    Attributes:
        duration: the time covered (s).
        net_displacement: the distance between the first and the last point (m).
        path_length: the length of the path sampled once per period (m).
        straightness: ``net_displacement / path_length`` (1: a straight line; NaN without motion).
        speed: ``net_displacement / duration`` (m/s).
    """

    duration: float
    net_displacement: float
    path_length: float
    straightness: float
    speed: float


def limb_columns(first_muscles: Sequence[int]) -> list[int]:
    """The columns of the phase monitor's ``phi`` (CPGs 2..n against CPG 1) that hold the phase
    differences of limbs 2.. against limb 1, given each limb's first muscle (limb 1's must be 0).

    The swimmer's arms start at muscles ``(0, 2, 4)``: columns ``[1, 3]``.
    """
    first = [int(m) for m in first_muscles]
    if len(first) < 2 or first[0] != 0 or len(set(first)) != len(first) or min(first) < 0:
        raise ValueError(f"need at least two distinct limbs, the first starting at muscle 0; got {first}")
    return [m - 1 for m in first[1:]]


def limb_phases(phi: Tensor | np.ndarray, first_muscles: Sequence[int]) -> Tensor:
    """The limb phase differences ``[..., L - 1]`` (wrapped to ``[-pi, pi)``) from the phase
    monitor's ``phi [..., n - 1]`` (recorded as ``"phase.phi"``)."""
    p = torch.as_tensor(phi, dtype=torch.float64)
    return wrap(p[..., limb_columns(first_muscles)])


def limb_visits(
    time: Tensor | np.ndarray,
    mu: Tensor | np.ndarray,
    e: Tensor | np.ndarray,
    phi: Tensor | np.ndarray,
    eps: float = EPS_STABLE,
    system: int = 0,
) -> list[LimbVisit]:
    """The visits of one system to the stable regime from regular samples.

    Args:
        time: the sample times ``[T]`` (s).
        mu: the bifurcation parameter ``[T]`` (or ``[T, 1]``).
        e: the performance ``[T]`` (or ``[T, 1]``).
        phi: the limb phase differences ``[T, d]`` (:func:`limb_phases`).
        eps: the stability threshold (0.001, section 4.1).
        system: the batch index stored in each visit.
    """
    t, m, ev = as_signal(time), as_signal(mu), as_signal(e)
    p = wrap(torch.as_tensor(phi, dtype=torch.float64))
    n = t.shape[0]
    if not (m.shape == ev.shape == (n,) and p.dim() == 2 and p.shape[0] == n):
        raise ValueError(
            f"expected time, mu, E of shape [T] and phi [T, d]; got {tuple(t.shape)}, {tuple(m.shape)}, "
            f"{tuple(ev.shape)}, {tuple(p.shape)}"
        )
    dt = sampling_interval(t)
    visits = []
    for i0, i1 in stable_stretches(m, eps):
        seg = ev[i0:i1]
        k = i0 + int(seg.argmax())
        visits.append(
            LimbVisit(
                system=system,
                start=float(t[i0]),
                duration=(i1 - i0) * dt,
                max_e=float(ev[k]),
                mean_e=float(seg.mean()),
                time_at_max=float(t[k]),
                phi_at_max=tuple(p[k].tolist()),
                phi=tuple(circular_mean(p[i0:i1], dim=0).tolist()),
                open=i0 == 0 or i1 == n,
                start_index=i0,
                stop_index=i1,
            )
        )
    return visits


def path_metrics(time: Tensor | np.ndarray, position: Tensor | np.ndarray, period: float) -> PathMetrics:
    """Distance and straightness of a path ``position [T, 2 or 3]`` sampled at ``time [T]``.

    The path length is that of the positions interpolated once per ``period`` (s) from the first
    sample (the last sample closes it), so the sway within a stroke does not count.
    """
    t = np.asarray(time, dtype=np.float64).reshape(-1)
    x = np.asarray(position, dtype=np.float64).reshape(len(t), -1)
    if len(t) < 2 or not period > 0:
        raise ValueError("need at least two samples and a positive period")
    ticks = np.append(np.arange(t[0], t[-1], period), t[-1])
    points = np.stack([np.interp(ticks, t, x[:, j]) for j in range(x.shape[1])], axis=1)
    net = float(np.linalg.norm(points[-1] - points[0]))
    length = float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum())
    duration = float(t[-1] - t[0])
    return PathMetrics(
        duration=duration,
        net_displacement=net,
        path_length=length,
        straightness=net / length if length > 0 else math.nan,
        speed=net / duration if duration > 0 else math.nan,
    )


def performance_bins(visits: Sequence[LimbVisit]) -> np.ndarray:
    """Figure 11's bins of a visit's highest E: 0.1 wide from 0 to 1, or on to the highest E."""
    top = max([1.0] + [v.max_e for v in visits])
    return np.arange(0.0, math.ceil(top * 10 - 1e-9) / 10 + 0.05, 0.1)


def _interval(i: Interval) -> dict[str, float]:
    return {"value": i.value, "low": i.low, "high": i.high}


def _comparison(c: Comparison, labels: tuple[str, str]) -> dict:
    return {labels[0]: _interval(c.a), labels[1]: _interval(c.b), "difference": _interval(c.difference)} | {
        "p_value": c.p_value
    }


def seed_statistics(
    visits: Sequence[Sequence[LimbVisit]],
    e: Tensor | np.ndarray,
    groups: Sequence[tuple[str, Sequence[int]]],
    edges: Sequence[float] | np.ndarray,
    threshold: float = HIGH_E,
    seed: int = 0,
) -> dict:
    """Figure 11's histograms with intervals, and the claim of sections 4.5-4.6 measured.

    Args:
        visits: each system's visits (the batch's systems in order).
        e: every system's performance samples ``[B, T]`` (the whole run, visits or not).
        groups: two ``(label, systems)``, e.g. ``("basic", range(8)), ("learning", range(8, 16))``.
        edges: the performance bins of the histograms.
        threshold: what counts as high performing (Figure 11's E > 0.6).
        seed: the seed of the resamples and permutations.

    Returns:
        A JSON-able dict: ``histograms`` (per group, the visit counts and total durations per bin
        of the visit's highest E, summed over its systems, with 95% bootstrap intervals over the
        systems) and ``high_E`` with four measures of "finds E > threshold", each per group with
        its interval, the difference (second group minus first) with its interval and a two-sided
        permutation p-value (:func:`~neurobody.analysis.bootstrap.compare_groups`): the fraction
        of systems with a visit above the threshold, the fraction of visits above it, the visits
        above it per system, and the fraction of all samples above it.
    """
    ev = np.asarray(e, dtype=np.float64)
    if ev.ndim != 2 or ev.shape[0] != len(visits):
        raise ValueError(f"e must be [B, T] with one row per system ({len(visits)}), got shape {ev.shape}")
    if len(groups) != 2:
        raise ValueError(f"need two groups (label, systems) to compare, got {len(groups)}")
    bins = np.asarray(edges, dtype=np.float64)
    labels = (groups[0][0], groups[1][0])
    members = [list(g[1]) for g in groups]
    histograms = {}
    per_group = []
    for label, systems in zip(labels, members, strict=True):
        if not systems:
            raise ValueError(f"group {label!r} has no systems")
        hists = [performance_histograms(list(visits[b]), bins) for b in systems]
        histograms[label] = {}
        for key, what in (("counts", "counts"), ("durations_s", "durations")):
            total, low, high = bootstrap_sums(np.stack([getattr(h, what) for h in hists]), seed=seed)
            histograms[label][key] = {"value": total.tolist(), "low": low.tolist(), "high": high.tolist()}
        high_visits = np.array([sum(v.max_e > threshold for v in visits[b]) for b in systems], dtype=np.float64)
        per_group.append(
            {
                "systems with a visit above": (np.minimum(high_visits, 1), None),
                "visits above (fraction of visits)": (high_visits, np.array([len(visits[b]) for b in systems])),
                "visits above per system": (high_visits, None),
                "time above (fraction of all samples)": (
                    (ev[systems] > threshold).sum(axis=1).astype(np.float64),
                    np.full(len(systems), ev.shape[1], dtype=np.float64),
                ),
            }
        )
    claims = {}
    for name, (num_a, den_a) in per_group[0].items():
        num_b, den_b = per_group[1][name]
        claims[name] = _comparison(compare_groups(num_a, num_b, den_a, den_b, seed=seed), labels)
    return {
        "bins": bins.tolist(),
        "systems": dict(zip(labels, (len(m) for m in members), strict=True)),
        "histograms": histograms,
        "high_E": {"threshold": threshold} | claims,
        "method": "95% percentile bootstrap over systems (10000 resamples); two-sided permutation test of the "
        "difference over system labels (10000 permutations)",
    }


def stall_diagnosis(
    time: Tensor | np.ndarray,
    e: Tensor | np.ndarray,
    e_d: Tensor | np.ndarray,
    mu: Tensor | np.ndarray,
    period: float,
    transient: float = 5.0,
    eps: float = EPS_STABLE,
    band: float = STALL_BAND,
) -> dict:
    """What holds systems between the stable regime and exploration, pooled over systems.

    Args:
        time: the sample times ``[T]`` (s), shared by the systems.
        e, e_d, mu: the performance, desired performance (eq 10) and bifurcation parameter
            (eq 9) of each system ``[B, T]`` (or ``[B, T, 1]``).
        period: the CPG period T (s): the ripple is measured per window of one period.
        transient: periods left out at the start (E builds up over tau_E = 5T).
        eps: the stable threshold of eq (8).
        band: the stall band's upper edge (:data:`STALL_BAND`).

    Returns:
        A JSON-able dict: ``ripple`` (per window of one period, ``(max E - min E) / (max E + min
        E)``, the +- fraction of E's swing around its midpoint: median, 10th and 90th
        percentiles), ``E_over_Ed`` (the ratio's median and the fraction of time it is >= 1),
        ``Ed_over_peak_E`` (E_d at each window's end over that window's highest E: median), and
        the fractions of time mu is stable (``< eps``), in the stall band (``eps <= mu < band``)
        and exploring (``>= band``).
    """
    t = np.asarray(time, dtype=np.float64).reshape(-1)
    ev, dv, mv = (np.asarray(x, dtype=np.float64).reshape(-1, len(t)) for x in (e, e_d, mu))
    if not (ev.shape == dv.shape == mv.shape) or not period > 0:
        raise ValueError(f"e, e_d, mu must share a shape [B, T], got {ev.shape}, {dv.shape}, {mv.shape}")
    keep = t >= t[0] + transient * period
    dt = float(np.median(np.diff(t)))
    per = max(1, round(period / dt))
    n = keep.sum() // per * per
    if n == 0:
        raise ValueError(f"the record ({t[-1] - t[0]:g} s) is shorter than the transient and one period")
    windows = [x[:, keep][:, :n].reshape(len(x), -1, per) for x in (ev, dv)]
    top, bottom = windows[0].max(axis=2), windows[0].min(axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        ripple = (top - bottom) / (top + bottom)
        ratio = ev[:, keep] / dv[:, keep]
        ed_peak = windows[1][:, :, -1] / top
    m = mv[:, keep]
    return {
        "ripple": {
            "median": float(np.nanmedian(ripple)),
            "p10": float(np.nanpercentile(ripple, 10)),
            "p90": float(np.nanpercentile(ripple, 90)),
        },
        "E_over_Ed": {"median": float(np.nanmedian(ratio)), "fraction_at_or_above_1": float((ratio >= 1).mean())},
        "Ed_over_peak_E": {"median": float(np.nanmedian(ed_peak))},
        "mu_fraction": {
            "stable": float((m < eps).mean()),
            "stall_band": float(((m >= eps) & (m < band)).mean()),
            "exploring": float((m >= band).mean()),
        },
        "band": [eps, band],
        "transient_periods": transient,
    }
