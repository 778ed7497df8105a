"""Figures of the paper from recorded runs (matplotlib, no display needed)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from matplotlib.colors import BoundaryNorm, LogNorm  # noqa: E402

from ..blocks.constants import EPS_STABLE  # noqa: E402
from ..blocks.performance import PAPER_CENTERS, PAPER_HEIGHTS, landscape  # noqa: E402
from .landscape_learning import LandscapeSequences  # noqa: E402
from .visits import (  # noqa: E402
    REGIONS,
    PerformanceHistogram,
    RegionStats,
    Visit,
    region_index,
    stable_stretches,
)

__all__ = [
    "plot_landscape",
    "plot_poincare_vs_parameter",
    "plot_epoch_time_course",
    "plot_visits_map",
    "plot_region_bars",
    "plot_performance_histograms",
    "plot_landscape_sequences",
]

PI_TICKS = ([-math.pi, -math.pi / 2, 0, math.pi / 2, math.pi], ["-π", "-π/2", "0", "π/2", "π"])


def _torus_axes(ax, title: str) -> None:
    ax.set_xlim(-math.pi, math.pi)
    ax.set_ylim(-math.pi, math.pi)
    ax.set_xticks(*PI_TICKS)
    ax.set_yticks(*PI_TICKS)
    ax.set_xlabel("φ12 (rad)")
    ax.set_ylabel("φ13 (rad)")
    ax.set_aspect("equal")
    ax.set_title(title)


def plot_landscape(
    points: np.ndarray,
    system: np.ndarray,
    final: np.ndarray,
    density: np.ndarray,
    path: str | Path,
    marks: Mapping[str, Sequence[float]] | None = None,
    title: str = "",
) -> None:
    """Figure 4: (A) the Poincare points of CPG 2 and 3 at each revolution of CPG 1, coloured
    by run, final points in black; (B) the density of points per bin (the stability map)."""
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 5))
    a.scatter(points[:, 0], points[:, 1], s=1, c=system, cmap="viridis", alpha=0.4, linewidths=0)
    a.scatter(final[:, 0], final[:, 1], s=12, c="k", marker="x", label="end of each run")
    for name, (x, y) in (marks or {}).items():
        a.scatter([x], [y], s=80, facecolors="none", edgecolors="r")
        a.annotate(name, (x, y), textcoords="offset points", xytext=(6, 6), color="r", fontsize=8)
    _torus_axes(a, "A: Poincaré points (φ12, φ13)")
    a.legend(loc="lower right", fontsize=7)
    extent = (-math.pi, math.pi, -math.pi, math.pi)
    im = b.imshow(
        density.T + 0.0, origin="lower", extent=extent, cmap="jet", norm=LogNorm(vmin=1, vmax=max(2, density.max()))
    )
    fig.colorbar(im, ax=b, label="points per bin")
    _torus_axes(b, "B: stability (density of points)")
    fig.suptitle(title, fontsize=9)
    write_figure(fig, path, dpi=120)


def plot_poincare_vs_parameter(
    parameter: np.ndarray,
    phi: np.ndarray,
    path: str | Path,
    label: str = "μ",
    title: str = "",
    lyapunov: tuple[np.ndarray, np.ndarray] | None = None,
) -> None:
    """Figure 3: the phases of CPG 2 and 3 at CPG 1's zero crossings, in (0, 2π), against a
    control parameter (one point per crossing after the transient). With ``lyapunov`` =
    ``(parameter per system, exponent per system)`` a third panel shows the largest Lyapunov
    exponent (1/s; the paper has none)."""
    rows = 2 if lyapunov is None else 3
    fig, axes = plt.subplots(rows, 1, figsize=(8, 3 * rows), sharex=True)
    for ax, j, name in ((axes[0], 0, "φ12"), (axes[1], 1, "φ13")):
        ax.scatter(parameter, np.mod(phi[:, j], 2 * math.pi), s=0.5, c="k", alpha=0.5, linewidths=0)
        ax.set_ylim(0, 2 * math.pi)
        ax.set_ylabel(f"{name} (rad)")
    if lyapunov is not None:
        axes[2].axhline(0.0, color="0.6", lw=0.8)
        axes[2].scatter(*lyapunov, s=12, c="tab:red")
        axes[2].set_ylabel("largest Lyapunov exponent (1/s)")
    axes[-1].set_xlabel(label)
    fig.suptitle(title, fontsize=9)
    write_figure(fig, path, dpi=120)


#: Figure 9's colour code of performance: blue to red over 0 <= E <= 1 in steps of 0.2.
E_LEVELS = np.linspace(0.0, 1.0, 6)
E_CMAP = matplotlib.colormaps["jet"].resampled(len(E_LEVELS) - 1)
E_NORM = BoundaryNorm(E_LEVELS, E_CMAP.N, clip=True)
REGION_COLOURS = dict(zip(REGIONS, ("tab:red", "tab:blue", "tab:green", "tab:orange"), strict=True))


def wrap_phase(phi: np.ndarray) -> np.ndarray:
    """Phases wrapped into [-pi, pi)."""
    return np.mod(phi + math.pi, 2 * math.pi) - math.pi


def write_figure(fig, path: str | Path, dpi: int = 110) -> None:
    """Lay ``fig`` out tightly, write it to ``path`` at ``dpi`` and close it."""
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)


def save_figure(fig, path: str | Path, title: str) -> None:
    """Save ``fig`` to ``path`` with ``title`` above it (none where empty), and close it."""
    if title:
        fig.suptitle(title, fontsize=9)
    write_figure(fig, path)


def plot_epoch_time_course(
    time: np.ndarray,
    mu: np.ndarray,
    e: np.ndarray,
    e_d: np.ndarray,
    z: np.ndarray,
    phi: np.ndarray,
    path: str | Path,
    eps: float = EPS_STABLE,
    title: str = "",
) -> None:
    """Figure 6: epochs of chaotic search, as stacked panels against time: the bifurcation
    parameter mu, the performance E with the desired performance E_d, the CPGs' control
    parameter z and the phases phi_12, phi_13; the stretches in the stable regime (mu < eps)
    are shaded. Inputs are one system's regular samples ``[T]`` (``[T, 1]`` accepted) and
    ``phi [T, 2]``."""
    t = np.asarray(time, dtype=float)
    mu, e, e_d, z = (np.asarray(x, dtype=float).reshape(len(t)) for x in (mu, e, e_d, z))
    phi = wrap_phase(np.asarray(phi, dtype=float).reshape(len(t), 2))
    dt = t[1] - t[0] if len(t) > 1 else 0.0
    fig, axes = plt.subplots(4, 1, figsize=(8, 7), sharex=True)
    axes[0].plot(t, mu, "k", lw=0.8)
    axes[0].set_ylabel("μ")
    axes[1].plot(t, e, "tab:red", lw=0.8, label="E")
    axes[1].plot(t, e_d, "tab:blue", lw=0.8, label="E_d")
    axes[1].set_ylabel("performance")
    axes[1].legend(loc="upper right", fontsize=7)
    axes[2].plot(t, z, "k", lw=0.8)
    axes[2].set_ylabel("z")
    axes[3].plot(t, phi[:, 0], ".", ms=1.5, color="tab:purple", label="φ12")
    axes[3].plot(t, phi[:, 1], ".", ms=1.5, color="tab:green", label="φ13")
    axes[3].set_ylim(-math.pi, math.pi)
    axes[3].set_yticks(*PI_TICKS)
    axes[3].set_ylabel("phase (rad)")
    axes[3].legend(loc="upper right", fontsize=7, markerscale=5)
    axes[3].set_xlabel("time (s)")
    for i0, i1 in stable_stretches(mu, eps):
        for ax in axes:
            ax.axvspan(t[i0], t[i1 - 1] + dt, color="0.85", lw=0, zorder=0)
    axes[0].set_title(f"shaded: stable regime (μ < {eps:g})", fontsize=8)
    save_figure(fig, path, title)


def plot_visits_map(
    points: Sequence[Visit] | np.ndarray,
    path: str | Path,
    colour_by: str | None = "E",
    values: np.ndarray | None = None,
    maxima: Sequence[Visit] | None = None,
    extent: tuple[float, float, float, float] = (-math.pi, math.pi, -math.pi, math.pi),
    title: str = "",
) -> None:
    """Figures 7A,D and 9: points visited in the stable regime on the torus (phi_12, phi_13).

    Args:
        points: either visits (each drawn at its phase of highest performance, valued by that
            performance: Figure 9B,E) or phases ``[M, 2]`` (e.g. from
            :func:`~neurobody.analysis.visits.stable_points`: Figures 7A,D and 9A,D).
        path: the PNG to write.
        colour_by: ``"E"`` (performance, blue to red over 0..1 in steps of 0.2, as Figure 9),
            ``"region"`` (the region A-D of each point) or ``None`` (black).
        values: the performance of each point ``[M]`` (needed with phases and ``"E"``).
        maxima: visits whose maxima to overlay (black-edged) on phase points.
        extent: the axes' limits ``(x0, x1, y0, y1)`` (rad); ``(-pi, 0, -pi, 0)`` magnifies
            the 3rd quadrant as Figure 9C,F.
        title: the figure's title.

    The performance landscape of eq (20) with Figure 5's Gaussians is drawn as grey contours,
    the quadrant borders dashed, each peak labelled A-D and the highest one circled.
    """
    if isinstance(points, np.ndarray) or not all(isinstance(v, Visit) for v in points):
        xy = wrap_phase(np.asarray(points, dtype=float).reshape(-1, 2))
        val = None if values is None else np.asarray(values, dtype=float).reshape(-1)
        size, edge = 4, "none"
    else:
        xy = np.array([v.phi_at_max for v in points], dtype=float).reshape(-1, 2)
        val = np.array([v.max_e for v in points], dtype=float)
        size, edge = 16, "k"
    fig, ax = plt.subplots(figsize=(5.6, 5))
    grid = np.linspace(-math.pi, math.pi, 121)
    g12, g13 = np.meshgrid(grid, grid, indexing="ij")
    p = landscape(
        torch.as_tensor(np.stack([g12, g13], axis=-1)),
        torch.as_tensor(PAPER_CENTERS, dtype=torch.float64),
        torch.as_tensor(PAPER_HEIGHTS, dtype=torch.float64),
        0.4,
    ).numpy()
    ax.contour(g12, g13, p, levels=[0.1, 0.3, 0.5, 0.7, 0.9], colors="0.6", linewidths=0.6, zorder=1)
    ax.axhline(0, color="0.5", lw=0.6, ls="--", zorder=1)
    ax.axvline(0, color="0.5", lw=0.6, ls="--", zorder=1)
    if colour_by == "E":
        if val is None:
            raise ValueError("colour_by='E' needs the performance of each point (values=...)")
        sc = ax.scatter(
            xy[:, 0], xy[:, 1], s=size, c=val, cmap=E_CMAP, norm=E_NORM, edgecolors=edge, linewidths=0.4, zorder=2
        )
        fig.colorbar(sc, ax=ax, ticks=E_LEVELS, label="performance E")
    elif colour_by == "region":
        colours = [REGION_COLOURS[REGIONS[i]] for i in region_index(xy).tolist()]
        ax.scatter(xy[:, 0], xy[:, 1], s=size, c=colours, edgecolors=edge, linewidths=0.4, zorder=2)
    elif colour_by is None:
        ax.scatter(xy[:, 0], xy[:, 1], s=size / 2, c="k", linewidths=0, zorder=2)
    else:
        raise ValueError(f"colour_by must be 'E', 'region' or None, got {colour_by!r}")
    if maxima:
        mx = np.array([v.phi_at_max for v in maxima], dtype=float)
        me = np.array([v.max_e for v in maxima], dtype=float)
        ax.scatter(mx[:, 0], mx[:, 1], s=16, c=me, cmap=E_CMAP, norm=E_NORM, edgecolors="k", linewidths=0.5, zorder=3)
    for name, (x, y) in zip(REGIONS, PAPER_CENTERS, strict=True):
        ax.annotate(name, (x, y), textcoords="offset points", xytext=(8, 8), fontsize=10, weight="bold", zorder=4)
    top = PAPER_CENTERS[int(np.argmax(PAPER_HEIGHTS))]
    ax.scatter([top[0]], [top[1]], s=220, facecolors="none", edgecolors="k", linewidths=1.2, zorder=4)
    _torus_axes(ax, "")
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    save_figure(fig, path, title)


def _grouped_bars(ax, x: np.ndarray, width: float, series: Sequence[np.ndarray], labels: Sequence[str]) -> None:
    for k, (y, label) in enumerate(zip(series, labels, strict=True)):
        ax.bar(x + (k - (len(series) - 1) / 2) * width, y, width=width, label=label)
    ax.legend(fontsize=7)


def plot_region_bars(
    stats_basic: Mapping[str, RegionStats],
    stats_learning: Mapping[str, RegionStats],
    path: str | Path,
    labels: tuple[str, str] = ("basic", "with reflex learning"),
    title: str = "",
) -> None:
    """Figure 7B,C,E,F: the total visit duration and the visit count of each region A-D, for
    the basic system and the system with reflex learning side by side (from
    :func:`~neurobody.analysis.visits.region_statistics`)."""
    x = np.arange(len(REGIONS))
    fig, (a, b) = plt.subplots(1, 2, figsize=(8, 3.4))
    for ax, field, ylabel in ((a, "total_duration", "visit duration (s)"), (b, "count", "visit count")):
        series = [np.array([getattr(s[r], field) for r in REGIONS], dtype=float) for s in (stats_basic, stats_learning)]
        _grouped_bars(ax, x, 0.38, series, labels)
        ax.set_xticks(x, REGIONS)
        ax.set_xlabel("region")
        ax.set_ylabel(ylabel)
    save_figure(fig, path, title)


def plot_performance_histograms(
    h_basic: PerformanceHistogram,
    h_learning: PerformanceHistogram,
    path: str | Path,
    labels: tuple[str, str] = ("basic", "with reflex learning"),
    title: str = "",
) -> None:
    """Figure 7's performance histograms: the number and the total duration of visits per bin
    of their highest performance, for the two systems side by side (from
    :func:`~neurobody.analysis.visits.performance_histograms`; both must use the same bins)."""
    if not np.array_equal(h_basic.edges, h_learning.edges):
        raise ValueError("the two histograms must have the same bin edges")
    edges = h_basic.edges
    x = 0.5 * (edges[:-1] + edges[1:])
    width = 0.4 * float(np.min(np.diff(edges)))
    fig, (a, b) = plt.subplots(1, 2, figsize=(8, 3.4))
    for ax, field, ylabel in ((a, "counts", "visit count"), (b, "durations", "visit duration (s)")):
        _grouped_bars(ax, x, width, [getattr(h, field) for h in (h_basic, h_learning)], labels)
        ax.set_xlabel("highest performance E of the visit")
        ax.set_ylabel(ylabel)
        ax.set_xticks(edges)
        ax.tick_params(axis="x", labelsize=7)
    save_figure(fig, path, title)


def plot_landscape_sequences(result: LandscapeSequences, path: str | Path, title: str) -> None:
    """Figure 8: the landscapes side by side, one row per sequence, the basic landscape S first;
    each panel is the density of Poincare points (Figure 4B) with the converged end points (x),
    the pattern learnt for at that step (red star) and the share of points in region A."""
    rows, cols = len(result.sequences), 1 + len(result.sequences[0])
    fig, axes = plt.subplots(rows, cols, figsize=(2.9 * cols, 2.9 * rows), squeeze=False)
    extent = (-math.pi, math.pi, -math.pi, math.pi)
    for r, (name, seq) in enumerate(zip("AB", result.sequences, strict=True)):
        panels = [("S", result.base, None)] + [(f"{name}{k + 1}", st.landscape, st.pattern) for k, st in enumerate(seq)]
        for c, (label, land, pattern) in enumerate(panels):
            ax = axes[r, c]
            dens = land.density().double().numpy()
            ax.imshow(np.log1p(dens.T), origin="lower", extent=extent, cmap="jet")
            ok = land.converged().numpy()
            fin = land.final.numpy()
            ax.scatter(fin[ok, 0], fin[ok, 1], s=14, c="w", marker="x", linewidths=0.8)
            if pattern is not None:
                ax.scatter([pattern[0]], [pattern[1]], s=90, c="r", marker="*", edgecolors="k", linewidths=0.5)
            ax.axhline(0, color="w", lw=0.5, ls="--")
            ax.axvline(0, color="w", lw=0.5, ls="--")
            ax.set_xticks(*PI_TICKS)
            ax.set_yticks(*PI_TICKS)
            ax.tick_params(labelsize=6)
            ax.set_xlabel("φ12 (rad)", fontsize=7)
            ax.set_ylabel("φ13 (rad)", fontsize=7)
            ax.set_title(f"{label}: share of A (2nd half) {land.region_share(land.duration / 2)['A']:.2f}", fontsize=8)
    save_figure(fig, path, title)
