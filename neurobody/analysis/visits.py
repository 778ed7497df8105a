"""Visits of the stable regime and their statistics (sections 4.3-4.4, Figures 5, 7 and 9).

The system is in the *stable regime* while the bifurcation parameter ``mu < 0.001`` (section
4.1). A *visit* is a maximal stretch of samples in the stable regime: the orbit has found a
pattern whose performance exceeds the desired level and is held there until the performance
decays (section 4.3). Visits are counted per phase region A-D (the four quadrants of the torus,
each holding one peak of the performance map of Figure 5) and summarised by their duration and
performance (Figure 7's bars and histograms, Figure 9's maps).

Everything works on regularly sampled records (``Simulator(..., every=k)``): sample ``i``
stands for the interval ``[t_i, t_i + dt)``, so a visit of ``n`` samples lasts ``n dt`` and the
durations of all visits add up to ``dt`` times the number of stable samples.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from ..blocks.constants import EPS_STABLE
from ..blocks.performance import PAPER_CENTERS
from ..blocks.performance import torus_distance as axis_distance
from ..recording import Run
from .phase_space import circular_mean, wrap

__all__ = [
    "REGIONS",
    "SCHEMES",
    "PERFORMANCE_BINS",
    "Visit",
    "RegionStats",
    "Residence",
    "PerformanceHistogram",
    "region_index",
    "region_of",
    "stable_stretches",
    "stable_points",
    "find_visits",
    "visits_of_run",
    "region_statistics",
    "residence",
    "performance_histograms",
]

#: The phase regions of Figure 5, in the order of :data:`~neurobody.blocks.performance.PAPER_CENTERS`.
REGIONS = ("A", "B", "C", "D")
#: The ways of assigning a phase to a region (see :func:`region_index`).
SCHEMES = ("quadrant", "nearest")
#: The default bins of the performance histograms: ten bins of width 0.1 over [0, 1].
PERFORMANCE_BINS = np.linspace(0.0, 1.0, 11)


@dataclass(frozen=True)
class Visit:
    """One stay of one system in the stable regime (``mu < eps``).

    Attributes:
        system: the batch index of the system.
        start: the time of its first stable sample (s).
        end: ``start + duration`` (s): the time of the first sample after it.
        duration: its length (s), the number of its samples times the sampling interval.
        region: the region ("A".."D") holding most of its samples.
        phi: the circular mean of its phases (phi_12, phi_13) (rad).
        max_e: the highest performance E reached in it.
        mean_e: its mean performance.
        phi_at_max: the phases at the sample of highest performance (rad; Figure 9B,E).
        open: ``True`` when it is cut by the start or the end of the record (its true duration
            is unknown, longer than ``duration``).
        start_index: the index of its first sample.
        stop_index: one past the index of its last sample.
    """

    system: int
    start: float
    end: float
    duration: float
    region: str
    phi: tuple[float, float]
    max_e: float
    mean_e: float
    phi_at_max: tuple[float, float]
    open: bool
    start_index: int
    stop_index: int


@dataclass(frozen=True)
class RegionStats:
    """Visits to one region (Figure 7B,C,E,F).

    Attributes:
        count: the number of visits.
        total_duration: their summed duration (s).
        mean_duration: ``total_duration / count`` (s; NaN without visits).
        residence_fraction: ``total_duration`` as a fraction of the observed time.
    """

    count: int
    total_duration: float
    mean_duration: float
    residence_fraction: float


@dataclass(frozen=True)
class Residence:
    """The time spent in one region (Figure 5's bars; Figure 9A,D in the stable regime).

    Attributes:
        time: the time with the phases in the region, in any regime (s).
        stable_time: the part of it in the stable regime (s).
        fraction: ``time`` over all the time observed.
        stable_fraction: ``stable_time`` over all the time in the stable regime (NaN if none).
    """

    time: float
    stable_time: float
    fraction: float
    stable_fraction: float


@dataclass(frozen=True)
class PerformanceHistogram:
    """The visits binned by their highest performance (Figure 7's performance histograms).

    Attributes:
        edges: the bin edges ``[K + 1]``.
        counts: the number of visits per bin ``[K]``.
        durations: their total duration per bin ``[K]`` (s).
    """

    edges: np.ndarray
    counts: np.ndarray
    durations: np.ndarray


def _phases(phi: Tensor | np.ndarray | Sequence) -> Tensor:
    p = torch.as_tensor(phi, dtype=torch.float64)
    if p.shape[-1:] != (2,):
        raise ValueError(f"phases must have a last dimension of 2 (phi_12, phi_13), got shape {tuple(p.shape)}")
    return p


def as_signal(x: Tensor | np.ndarray | Sequence) -> Tensor:
    """A recorded scalar signal ``[..., T]`` (a trailing port dimension of 1 is dropped)."""
    x = torch.as_tensor(x, dtype=torch.float64)
    return x[..., 0] if x.dim() > 1 and x.shape[-1] == 1 else x


def sampling_interval(time: Tensor) -> float:
    """The (regular) interval of samples ``[..., T]``."""
    if time.shape[-1] < 2:
        raise ValueError("need at least two samples to know the sampling interval")
    steps = torch.diff(time, dim=-1)
    dt = float(steps.reshape(-1)[0])
    if not (dt > 0 and torch.allclose(steps, torch.full_like(steps, dt), rtol=1e-6, atol=1e-9 * max(1.0, dt))):
        raise ValueError("the records must be regularly sampled (constant, positive time steps)")
    return dt


def region_index(
    phi: Tensor | np.ndarray | Sequence,
    scheme: str = "quadrant",
    centers: Sequence[Sequence[float]] = PAPER_CENTERS,
) -> Tensor:
    """The region (0..3 for A..D) of each phase pair ``[..., 2]``, wrapped to ``[-pi, pi)`` first.

    Schemes:
        ``"quadrant"``: the quadrants of section 4.2: A is the 3rd (phi_12 < 0, phi_13 < 0), B the
            2nd (phi_12 < 0 <= phi_13), C the 4th (phi_13 < 0 <= phi_12), D the 1st; a zero phase
            counts as positive. These hold Figure 5's peaks A(-1.4, -1.3), B(-1.9, 1.5),
            C(1.5, -1.9), D(1.8, 1.8).
        ``"nearest"``: the nearest of ``centers`` on the torus (eqs 21-22's per-axis distance).

    Returns:
        A long tensor ``[...]``.
    """
    p = wrap(_phases(phi))
    if scheme == "quadrant":
        return 2 * (p[..., 0] >= 0).long() + (p[..., 1] >= 0).long()
    if scheme == "nearest":
        c = wrap(torch.as_tensor(centers, dtype=torch.float64))
        return axis_distance(p.unsqueeze(-2), c).square().sum(dim=-1).argmin(dim=-1)
    raise ValueError(f"unknown region scheme {scheme!r}; choose one of {', '.join(SCHEMES)}")


def region_of(
    phi: Tensor | np.ndarray | Sequence,
    scheme: str = "quadrant",
    centers: Sequence[Sequence[float]] = PAPER_CENTERS,
) -> np.ndarray:
    """The region labels "A".."D" of phase pairs ``[..., 2]`` (see :func:`region_index`).

    Returns a string array ``[...]`` (0-d for a single pair; ``str()`` it for a plain string).
    """
    return np.asarray(REGIONS)[region_index(phi, scheme, centers).numpy()]


def stable_stretches(mu: Tensor | np.ndarray | Sequence, eps: float = EPS_STABLE) -> list[tuple[int, int]]:
    """The maximal runs of samples with ``mu < eps`` in a trace ``[T]``, as ``(start, stop)``
    index pairs (``stop`` exclusive), in time order. NaN counts as not stable."""
    stable = (as_signal(mu) < eps).to(torch.int8)
    if stable.dim() != 1:
        raise ValueError(f"mu must be one trace [T] (or [T, 1]), got shape {tuple(stable.shape)}")
    zero = torch.zeros(1, dtype=torch.int8)
    change = torch.diff(stable, prepend=zero, append=zero)
    starts = (change == 1).nonzero().flatten().tolist()
    stops = (change == -1).nonzero().flatten().tolist()
    return list(zip(starts, stops, strict=True))


def stable_points(
    phi: Tensor | np.ndarray | Sequence,
    mu: Tensor | np.ndarray | Sequence,
    e: Tensor | np.ndarray | Sequence,
    eps: float = EPS_STABLE,
) -> tuple[Tensor, Tensor]:
    """The phases ``[M, 2]`` (wrapped) and performances ``[M]`` of all samples in the stable
    regime, from records of any leading shape (``phi [..., 2]``, ``mu`` and ``e [...]``):
    the visited points of Figures 7A,D and 9A,D."""
    p, m, ev = _phases(phi), as_signal(mu), as_signal(e)
    stable = m < eps
    return wrap(p[stable]), ev[stable]


def find_visits(
    time: Tensor | np.ndarray | Sequence,
    mu: Tensor | np.ndarray | Sequence,
    e: Tensor | np.ndarray | Sequence,
    phi: Tensor | np.ndarray | Sequence,
    eps: float = EPS_STABLE,
    min_duration: float = 0.0,
    system: int = 0,
    scheme: str = "quadrant",
) -> list[Visit]:
    """The visits of one system to the stable regime (section 4.3), from regular samples.

    Args:
        time: the sample times ``[T]`` (s), regularly spaced.
        mu: the bifurcation parameter ``[T]`` (or ``[T, 1]``, as recorded).
        e: the performance E ``[T]`` (or ``[T, 1]``).
        phi: the phase differences (phi_12, phi_13) ``[T, 2]`` (rad).
        eps: the stability threshold (0.001 in the paper).
        min_duration: drop visits shorter than this (s); open visits are judged by the part seen.
        system: the batch index to store in each visit.
        scheme: how phases map to regions (:func:`region_index`).

    Returns:
        The visits in time order; one that touches the first or last sample has ``open=True``.
    """
    t, m, ev, p = as_signal(time), as_signal(mu), as_signal(e), wrap(_phases(phi))
    n = t.shape[0]
    if not (m.shape == ev.shape == t.shape == (n,) and p.shape == (n, 2)):
        raise ValueError(
            f"expected time, mu, E of shape [T] (or [T, 1]) and phi [T, 2]; got {tuple(t.shape)}, "
            f"{tuple(m.shape)}, {tuple(ev.shape)}, {tuple(p.shape)}"
        )
    dt = sampling_interval(t)
    regions = region_index(p, scheme)
    visits = []
    for i0, i1 in stable_stretches(m, eps):
        duration = (i1 - i0) * dt
        if duration < min_duration:
            continue
        seg_e, seg_p = ev[i0:i1], p[i0:i1]
        k = int(seg_e.argmax())
        start = float(t[i0])
        visits.append(
            Visit(
                system=system,
                start=start,
                end=start + duration,
                duration=duration,
                region=REGIONS[int(torch.bincount(regions[i0:i1], minlength=len(REGIONS)).argmax())],
                phi=tuple(circular_mean(seg_p, dim=0).tolist()),
                max_e=float(seg_e[k]),
                mean_e=float(seg_e.mean()),
                phi_at_max=tuple(seg_p[k].tolist()),
                open=i0 == 0 or i1 == n,
                start_index=i0,
                stop_index=i1,
            )
        )
    return visits


def visits_of_run(
    run: Run, eps: float = EPS_STABLE, min_duration: float = 0.0, scheme: str = "quadrant"
) -> list[Visit]:
    """The visits of every system of a run (:func:`find_visits` per batch element), system by
    system. The run must record ``controller.mu``, ``performance.E`` and ``phase.phi``."""
    rec = run.records
    keys = (("controller", "mu"), ("performance", "E"), ("phase", "phi"))
    missing = [".".join(k) for k in keys if k not in rec.keys(include_nested=True)]
    if missing:
        raise KeyError(f"the run did not record {', '.join(missing)} (pass them to Simulator(record=...))")
    mu, e, phi, time = (rec[k] for k in (*keys, "time"))
    return [
        v
        for b in range(rec.batch_size[0])
        for v in find_visits(time[b], mu[b], e[b], phi[b], eps, min_duration, system=b, scheme=scheme)
    ]


def region_statistics(visits: Sequence[Visit], total_time: float) -> dict[str, RegionStats]:
    """Visit count, total and mean duration and residence fraction per region (Figure 7B,C,E,F).

    ``total_time`` is the observed time the fractions refer to: for visits of several systems,
    the sum of their record lengths. Open visits count like the others (filter them out first to
    count only complete ones).
    """
    if not total_time > 0:
        raise ValueError(f"total_time must be > 0, got {total_time}")
    out = {}
    for r in REGIONS:
        durations = [v.duration for v in visits if v.region == r]
        total = float(sum(durations))
        out[r] = RegionStats(
            count=len(durations),
            total_duration=total,
            mean_duration=total / len(durations) if durations else math.nan,
            residence_fraction=total / total_time,
        )
    return out


def residence(
    phi: Tensor | np.ndarray | Sequence,
    mu: Tensor | np.ndarray | Sequence,
    time: Tensor | np.ndarray | Sequence,
    eps: float = EPS_STABLE,
    scheme: str = "quadrant",
) -> dict[str, Residence]:
    """The time spent in each region, in all and in the stable regime, from regular samples.

    Args:
        phi: the phases ``[..., T, 2]`` (any leading shape, e.g. ``[B, T, 2]`` for a batch).
        mu: the bifurcation parameter ``[..., T]`` (or ``[..., T, 1]``).
        time: the sample times ``[..., T]`` (or ``[T]``), regularly spaced (s).
        eps: the stability threshold.
        scheme: how phases map to regions (:func:`region_index`).
    """
    regions = region_index(phi, scheme)
    stable = as_signal(mu) < eps
    if regions.shape != stable.shape:
        raise ValueError(f"phi [..., 2] and mu [...] must match, got {tuple(regions.shape)} and {tuple(stable.shape)}")
    dt = sampling_interval(as_signal(time))
    n_all, n_stable = regions.numel(), int(stable.sum())
    out = {}
    for i, r in enumerate(REGIONS):
        here = regions == i
        k, ks = int(here.sum()), int((here & stable).sum())
        out[r] = Residence(
            time=k * dt,
            stable_time=ks * dt,
            fraction=k / n_all,
            stable_fraction=ks / n_stable if n_stable else math.nan,
        )
    return out


def performance_histograms(
    visits: Sequence[Visit], bins: np.ndarray | Sequence[float] = PERFORMANCE_BINS
) -> PerformanceHistogram:
    """The number and total duration of visits per bin of their highest performance ``max_e``
    (Figure 7's histograms). Values beyond the outer edges go to the outer bins, so the counts
    sum to the number of visits and the durations to their total duration."""
    edges = np.asarray(bins, dtype=np.float64)
    if edges.ndim != 1 or len(edges) < 2 or np.any(np.diff(edges) <= 0):
        raise ValueError("bins must be at least two increasing edges")
    e = np.clip(np.array([v.max_e for v in visits], dtype=np.float64), edges[0], edges[-1])
    d = np.array([v.duration for v in visits], dtype=np.float64)
    counts, _ = np.histogram(e, bins=edges)
    durations, _ = np.histogram(e, bins=edges, weights=d)
    return PerformanceHistogram(edges=edges, counts=counts, durations=durations)
