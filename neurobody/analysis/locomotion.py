"""Locomotion analysis of the robots' explorations (sections 4.5-4.6, Figures 11-16).

A robot has several limbs, each driven by one or more antagonistic muscle pairs, and each muscle
by its own CPG. As in Figure 11 the behaviour is summarised by the phase differences between the
limbs: a limb's phase is the phase of the CPG of its first muscle, so the phase differences
``phi_1j`` of limb ``j`` against limb 1 are columns of the phase monitor's ``phi`` (the phases of
CPGs 2..n against CPG 1, section 4.1).

A *visit* is a maximal stretch of samples in the stable regime (``mu < 0.001``), as for the
mass-spring (:mod:`neurobody.analysis.visits`); a robot's visit keeps every limb phase difference
(two for the three-fin swimmer, three for the quadruped) instead of a region of the phase torus.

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
from .phase_space import circular_mean, wrap
from .visits import _sampling_interval, _signal, stable_stretches

__all__ = ["LimbVisit", "PathMetrics", "limb_columns", "limb_phases", "limb_visits", "path_metrics"]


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
    t, m, ev = _signal(time), _signal(mu), _signal(e)
    p = wrap(torch.as_tensor(phi, dtype=torch.float64))
    n = t.shape[0]
    if not (m.shape == ev.shape == (n,) and p.dim() == 2 and p.shape[0] == n):
        raise ValueError(
            f"expected time, mu, E of shape [T] and phi [T, d]; got {tuple(t.shape)}, {tuple(m.shape)}, "
            f"{tuple(ev.shape)}, {tuple(p.shape)}"
        )
    dt = _sampling_interval(t)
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
