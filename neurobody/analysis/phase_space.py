"""Phase-space tools on the torus of phase differences (section 4.2, Figures 3-4).

Phases are in radians, wrapped to ``[-pi, pi)`` (``wrap`` is the blocks'
:func:`~neurobody.blocks.cpg.wrap_angle`). Everything here works on plain tensors so it applies to
any recorded run (events of the phase monitor, or samples of ``phase.phi``).
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ..blocks.cpg import wrap_angle as wrap
from ..blocks.performance import torus_distance as axis_distance

__all__ = [
    "wrap",
    "torus_distance",
    "circular_mean",
    "phase_grid",
    "random_phases",
    "cluster_points",
    "density_map",
    "last_points",
    "phase_wander",
]


def torus_distance(a: Tensor, b: Tensor) -> Tensor:
    """Euclidean distance on the torus between points ``[..., d]``: the norm of eqs (21)-(22)'s
    per-axis distances ``min(|d|, 2pi - |d|)`` of the wrapped points (any angles accepted)."""
    return torch.linalg.vector_norm(axis_distance(wrap(a), wrap(b)), dim=-1)


def circular_mean(phi: Tensor, dim: int = 0) -> Tensor:
    """The circular mean of angles along ``dim``, in ``[-pi, pi)``."""
    return wrap(torch.atan2(torch.sin(phi).mean(dim), torch.cos(phi).mean(dim)))


def phase_grid(size: int, xi: float = 0.01, seed: int = 0, n_oscillators: int = 3) -> Tensor:
    """Figure 4's initial phases: a uniform ``size`` x ``size`` grid over the torus of
    (phi_12, phi_13), each point moved by a small Gaussian deviation of standard deviation ``xi``.

    Returns ``[size**2, n_oscillators]`` initial phases (oscillator 1 at 0, the others at phi_1j;
    for more than 3 oscillators the extra ones start at 0 too).
    """
    if size < 1:
        raise ValueError(f"grid size must be >= 1, got {size}")
    axis = -math.pi + (torch.arange(size, dtype=torch.float64) + 0.5) * (2 * math.pi / size)
    g12, g13 = torch.meshgrid(axis, axis, indexing="ij")
    gen = torch.Generator().manual_seed(seed)
    dev = xi * torch.randn(size * size, 2, generator=gen, dtype=torch.float64)
    phases = torch.zeros(size * size, n_oscillators, dtype=torch.float64)
    phases[:, 1] = g12.flatten()
    phases[:, 2] = g13.flatten()
    phases[:, 1:3] = wrap(phases[:, 1:3] + dev)
    return phases


def random_phases(count: int, seed: int = 0, n_oscillators: int = 3) -> Tensor:
    """``count`` random initial phases ``[count, n_oscillators]`` from a generator seeded with
    ``seed``: oscillator 1 at 0, the others uniform on the circle (in ``[-pi, pi)``)."""
    gen = torch.Generator().manual_seed(seed)
    phases = torch.zeros(count, n_oscillators, dtype=torch.float64)
    phases[:, 1:] = wrap(2 * math.pi * torch.rand(count, n_oscillators - 1, generator=gen, dtype=torch.float64))
    return phases


def cluster_points(points: Tensor, radius: float = 0.3) -> list[dict]:
    """Greedy clusters of points ``[M, d]`` on the torus: each point joins the first cluster
    whose centre lies within ``radius``; centres are circular means. Sorted by size."""
    clusters: list[dict] = []
    members: list[list[int]] = []
    for i, p in enumerate(points):
        for c, idx in zip(clusters, members, strict=True):
            if float(torus_distance(p, c["center"])) < radius:
                idx.append(i)
                c["center"] = circular_mean(points[idx], dim=0)
                break
        else:
            clusters.append({"center": p.clone()})
            members.append([i])
    out = [
        {"center": [float(v) for v in c["center"]], "count": len(idx), "members": idx}
        for c, idx in zip(clusters, members, strict=True)
    ]
    return sorted(out, key=lambda c: -c["count"])


def density_map(points: Tensor, bins: int = 40) -> Tensor:
    """A ``bins`` x ``bins`` histogram of 2-D torus points over ``[-pi, pi)^2`` (Figure 4B)."""
    idx = ((wrap(points[:, :2]) + math.pi) / (2 * math.pi) * bins).long().clamp_(0, bins - 1)
    flat = idx[:, 0] * bins + idx[:, 1]
    return torch.bincount(flat, minlength=bins * bins).reshape(bins, bins)


def last_points(batch: Tensor, values: Tensor, n_systems: int, k: int = 1) -> tuple[Tensor, Tensor]:
    """The last ``k`` event values of each system (``[n_systems, k, d]``) and, per system, the
    circular spread of those ``k`` points (the largest torus distance from their mean; NaN when
    a system has fewer than ``k`` events)."""
    d = values.shape[-1]
    out = torch.full((n_systems, k, d), float("nan"), dtype=values.dtype)
    for b in range(n_systems):
        v = values[batch == b]
        if len(v):
            out[b, -min(k, len(v)) :] = v[-k:]
    mean = circular_mean(out, dim=1)
    spread = torus_distance(out, mean[:, None]).amax(dim=1)
    return out, spread


def phase_wander(
    batch: Tensor, time: Tensor, values: Tensor, n_systems: int, after: float = 0.0, bins: int = 10
) -> tuple[Tensor, Tensor]:
    """How much each system's phases wander: its Poincare points (events ``batch``, ``time``,
    ``values [M, 2]``) from time ``after`` on.

    Returns ``(step, cells)``, each ``[n_systems]``: the mean torus distance between successive
    points (the phase change per revolution, rad; NaN with fewer than two points) and the
    fraction of the ``bins`` x ``bins`` cells of the torus the points fell in (0 without points;
    at most the number of points over ``bins**2``). A locked run has a step near 0 and one cell.
    """
    step = torch.full((n_systems,), float("nan"), dtype=torch.float64)
    cells = torch.zeros(n_systems, dtype=torch.float64)
    late = time >= after
    for b in range(n_systems):
        pts = values[late & (batch == b)]
        if len(pts) > 1:
            step[b] = torus_distance(pts[1:], pts[:-1]).mean()
        if len(pts):
            cells[b] = float((density_map(pts, bins) > 0).sum()) / bins**2
    return step, cells
