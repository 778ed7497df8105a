"""Figures of the robots' explorations (Shim & Husbands 2015, sections 4.5-4.6, Figures 11-16).

Companions of :mod:`neurobody.analysis.locomotion` (visits with limb phase differences, path
straightness). Performance is colour coded as in Figure 11: black for a very poor behaviour
(E < 0.2), blue to red over 0.2 <= E <= 0.6, red for a high performing one (E > 0.6).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import BoundaryNorm, ListedColormap  # noqa: E402

from ..blocks.constants import EPS_STABLE  # noqa: E402
from .locomotion import HIGH_E, LOW_E, STALL_BAND, LimbVisit, performance_bins  # noqa: E402
from .plotting import PI_TICKS, save_figure, wrap_phase  # noqa: E402
from .visits import performance_histograms, stable_stretches  # noqa: E402

__all__ = [
    "HIGH_E",
    "LOW_E",
    "ExplorationGroup",
    "Oscillations",
    "plot_time_courses",
    "plot_limb_phase_exploration",
    "plot_visit_performance",
    "plot_histogram_intervals",
    "plot_stall",
    "plot_snapshots",
    "plot_oscillations",
    "plot_distance",
]

_LEVELS = np.linspace(LOW_E, HIGH_E, 5)
#: Figure 11's colour code as a colour map and norm (use with ``extend="both"`` colour bars).
E11_CMAP = ListedColormap(matplotlib.colormaps["jet"](np.linspace(0.05, 0.8, len(_LEVELS) - 1))).with_extremes(
    under="k", over="red"
)
E11_NORM = BoundaryNorm(_LEVELS, E11_CMAP.N)
#: The colours of the two systems of Figure 12 (basic over adaptation).
_GROUP_COLOURS = ("tab:blue", "tab:red")
_HIGH_MARKERS = (dict(marker="o", facecolors="none", edgecolors="cyan"), dict(marker="x", c="gold"))


@dataclass
class ExplorationGroup:
    """The visits of one kind of system (basic, or with reflex learning) for Figures 11-12.

    Attributes:
        label: e.g. ``"basic"``.
        visits: its :class:`~neurobody.analysis.locomotion.LimbVisit` s, all systems together.
        points: the limb phase differences of the samples in its visits ``[M, d]`` (rad).
        values: their performance ``[M]``.
    """

    label: str
    visits: Sequence[LimbVisit]
    points: np.ndarray
    values: np.ndarray


@dataclass
class Oscillations:
    """One behaviour's oscillations for Figure 15: joint angles, a second signal, CPG outputs.

    Attributes:
        label: e.g. ``"high performer, E = 0.81"``.
        time: ``[T]`` (s).
        joints: the muscle joints' angles ``[T, J]`` (rad), named by ``joint_names``.
        second: the second panel's signals ``[T, K]`` (the swimmer's fin angles, Figure 15 A2;
            the quadruped's muscle tensions, Figure 16), named by ``second_names``.
        second_label: its axis label.
        cpg_x: the CPGs' outputs ``x [T, n]`` (Figure 15 A3 plots CPGs 2..n against CPG 1).
    """

    label: str
    time: np.ndarray
    joints: np.ndarray
    joint_names: Sequence[str]
    second: np.ndarray
    second_names: Sequence[str]
    second_label: str
    cpg_x: np.ndarray


def plot_time_courses(
    time: np.ndarray,
    e: np.ndarray,
    e_d: np.ndarray,
    mu: np.ndarray,
    columns: Sequence[tuple[str, Sequence[int]]],
    path: str | Path,
    eps: float = EPS_STABLE,
    title: str = "",
) -> None:
    """Time courses of the performance E, the desired performance E_d (eq 10) and the
    bifurcation parameter mu (eq 9) of every system, one panel each, the systems of each column
    group (e.g. ``[("basic", [0, 1]), ("with reflex learning", [2, 3])]``) side by side; the
    stable regime (mu < eps) is shaded. ``time [T]``, the others ``[B, T]`` (or ``[B, T, 1]``)."""
    t = np.asarray(time, dtype=float).reshape(-1)
    e, e_d, mu = (np.asarray(x, dtype=float).reshape(-1, len(t)) for x in (e, e_d, mu))
    rows = max(len(members) for _, members in columns)
    fig, axes = plt.subplots(rows, len(columns), figsize=(6 * len(columns), 1.6 * rows + 0.6), squeeze=False)
    dt = t[1] - t[0] if len(t) > 1 else 0.0
    for c, (label, members) in enumerate(columns):
        for r in range(rows):
            ax = axes[r, c]
            if r >= len(members):
                ax.axis("off")
                continue
            b = members[r]
            ax.plot(t, e[b], "tab:red", lw=0.8, label="E")
            ax.plot(t, e_d[b], "tab:blue", lw=0.8, label="E_d")
            ax.set_ylabel(f"system {b}", fontsize=8)
            for i0, i1 in stable_stretches(mu[b], eps):
                ax.axvspan(t[i0], t[i1 - 1] + dt, color="0.85", lw=0, zorder=0)
            twin = ax.twinx()
            twin.plot(t, mu[b], "k", lw=0.5, alpha=0.6)
            twin.set_ylim(0, 1.05)
            twin.tick_params(labelsize=6)
            twin.set_ylabel("μ", fontsize=7)
            ax.tick_params(labelsize=7)
            if r == 0:
                ax.set_title(f"{label}  (shaded: stable, μ < {eps:g}; black: μ)", fontsize=9)
                ax.legend(loc="upper right", fontsize=7)
        axes[min(rows, len(members)) - 1, c].set_xlabel("time (s)")
    save_figure(fig, path, title)


def _phase_pairs(d: int) -> list[tuple[int, int]]:
    """The panels of a d-dimensional limb phase: (phi_12, phi_13), (phi_12, phi_14), ..."""
    return [(0, j) for j in range(1, d)] if d > 1 else [(0, 0)]


def _phase_axes(ax, i: int, j: int) -> None:
    ax.set_xlim(-math.pi, math.pi)
    ax.set_ylim(-math.pi, math.pi)
    ax.set_xticks(*PI_TICKS)
    ax.set_yticks(*PI_TICKS)
    ax.set_xlabel(f"φ1{i + 2} (rad)")
    ax.set_ylabel(f"φ1{j + 2} (rad)")
    ax.set_aspect("equal")


def _bins(groups: Sequence[ExplorationGroup]) -> np.ndarray:
    return performance_bins([v for g in groups for v in g.visits])


def plot_limb_phase_exploration(groups: Sequence[ExplorationGroup], path: str | Path, title: str = "") -> None:
    """Figure 11: per system kind, (A1/B1) the limb phase differences of the samples in visits
    coloured by performance (black E < 0.2, blue to red 0.2-0.6, red > 0.6) with each visit's
    point of highest performance outlined, and (A2-A3/B2-B3) the visit count and the visit
    duration per bin of the visit's highest performance."""
    d = np.asarray(groups[0].points).shape[-1]
    pairs = _phase_pairs(d)
    edges = _bins(groups)
    ncol = len(pairs) + 2
    fig, axes = plt.subplots(len(groups), ncol, figsize=(4.2 * ncol, 4.0 * len(groups)), squeeze=False)
    for r, g in enumerate(groups):
        pts = wrap_phase(np.asarray(g.points, dtype=float).reshape(-1, d))
        val = np.asarray(g.values, dtype=float).reshape(-1)
        top = np.array([v.phi_at_max for v in g.visits], dtype=float).reshape(-1, d)
        top_e = np.array([v.max_e for v in g.visits], dtype=float)
        for c, (i, j) in enumerate(pairs):
            ax = axes[r, c]
            sc = ax.scatter(pts[:, i], pts[:, j], s=3, c=val, cmap=E11_CMAP, norm=E11_NORM, linewidths=0)
            ax.scatter(
                top[:, i], top[:, j], s=22, c=top_e, cmap=E11_CMAP, norm=E11_NORM, edgecolors="k", linewidths=0.6
            )
            _phase_axes(ax, i, j)
            ax.set_title(f"{'AB'[r % 2]}1 {g.label}: stable patterns", fontsize=9)
        fig.colorbar(sc, ax=axes[r, len(pairs) - 1], extend="both", label="performance E", shrink=0.8)
        hist = performance_histograms(list(g.visits), edges)
        centres = 0.5 * (edges[:-1] + edges[1:])
        colours = E11_CMAP(E11_NORM(centres))
        for c, (values, ylabel) in enumerate(((hist.counts, "visit count"), (hist.durations, "visit duration (s)"))):
            ax = axes[r, len(pairs) + c]
            ax.bar(centres, values, width=0.09, color=colours, edgecolor="k", linewidth=0.4)
            ax.set_xlabel("highest performance E of the visit")
            ax.set_ylabel(ylabel)
            ax.set_title(f"{'AB'[r % 2]}{c + 2} {g.label}: {len(g.visits)} visits", fontsize=9)
            ax.set_xticks(edges[::2])
            if c == 0:
                ax.yaxis.get_major_locator().set_params(integer=True)
    save_figure(fig, path, title)


def plot_visit_performance(
    groups: Sequence[ExplorationGroup], duration: float, path: str | Path, title: str = ""
) -> None:
    """Figure 12: (left) the time course of the highest performance of each visit over the
    ``duration`` explored, one panel per system kind, colour coded as Figure 11; (right) the limb
    phases of the visits superposed, the second kind (adaptation, red) under the first (basic,
    blue), those above E = 0.6 marked by cyan circles (first kind) and yellow crosses (second)."""
    fig = plt.figure(figsize=(12, 3.2 * len(groups)))
    grid = fig.add_gridspec(len(groups), 2, width_ratios=(1.6, 1))
    top = max([1.0] + [v.max_e for g in groups for v in g.visits])
    first = None
    for r, g in enumerate(groups):
        ax = fig.add_subplot(grid[r, 0], sharex=first, sharey=first)
        first = first or ax
        ax.set_ylim(0, 1.05 * top)
        ax.set_xlim(0, duration)
        t = np.array([v.time_at_max for v in g.visits], dtype=float)
        e = np.array([v.max_e for v in g.visits], dtype=float)
        ax.scatter(t, e, s=14, c=e, cmap=E11_CMAP, norm=E11_NORM, edgecolors="k", linewidths=0.3)
        ax.axhline(HIGH_E, color="0.5", lw=0.6, ls="--")
        ax.set_ylabel("max E of a visit")
        ax.set_title(f"{g.label}: {len(g.visits)} visits, {int((e > HIGH_E).sum())} above E = {HIGH_E}", fontsize=9)
        ax.set_xlabel("time (s)")
    ax = fig.add_subplot(grid[:, 1])
    j = min(1, np.asarray(groups[0].points).shape[-1] - 1)  # (phi_12, phi_13)
    for k in reversed(range(len(groups))):  # the basic system's points on top, as in Figure 12
        pts = wrap_phase(np.asarray(groups[k].points, dtype=float))
        if pts.size:
            ax.scatter(pts[:, 0], pts[:, j], s=3, c=_GROUP_COLOURS[k % 2], linewidths=0, label=groups[k].label)
    for k, g in enumerate(groups):
        high = np.array([v.phi_at_max for v in g.visits if v.max_e > HIGH_E], dtype=float)
        if high.size:
            ax.scatter(high[:, 0], high[:, j], s=40, label=f"{g.label}, E > {HIGH_E}", **_HIGH_MARKERS[k % 2])
    _phase_axes(ax, 0, j)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2)
    ax.set_title("visited limb phases superposed", fontsize=9)
    save_figure(fig, path, title)


def _interval_bars(ax, x: np.ndarray, width: float, entry: dict, label: str, colour: str) -> None:
    value, low, high = (np.asarray(entry[k], dtype=float) for k in ("value", "low", "high"))
    err = np.stack([value - low, high - value])
    ax.bar(x, value, width=width, color=colour, alpha=0.75, label=label, edgecolor="k", linewidth=0.3)
    ax.errorbar(x, value, yerr=np.nan_to_num(err), fmt="none", ecolor="k", elinewidth=0.8, capsize=2)


def plot_histogram_intervals(statistics: dict, path: str | Path, title: str = "") -> None:
    """Figure 11's histograms of two kinds of system on the same axes with their 95% bootstrap
    intervals over systems (the visit count and the total visit duration per bin of the visit's
    highest E), and the fractions above E = 0.6 with their intervals and permutation p-values;
    ``statistics`` is :func:`~neurobody.analysis.locomotion.seed_statistics`'s dict."""
    edges = np.asarray(statistics["bins"], dtype=float)
    centres, width = 0.5 * (edges[:-1] + edges[1:]), 0.4 * np.diff(edges)
    labels = list(statistics["histograms"])
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.0))
    for c, (key, ylabel) in enumerate((("counts", "visit count"), ("durations_s", "total visit duration (s)"))):
        ax = axes[c]
        for k, label in enumerate(labels):
            n = statistics["systems"][label]
            offset = (k - 0.5) * width
            _interval_bars(
                ax,
                centres + offset,
                width,
                statistics["histograms"][label][key],
                f"{label} ({n})",
                _GROUP_COLOURS[k % 2],
            )
        ax.axvline(HIGH_E, color="0.5", lw=0.6, ls="--")
        ax.set_xlabel("highest performance E of the visit")
        ax.set_ylabel(ylabel)
        ax.set_xticks(edges[::2])
        ax.legend(fontsize=8)
    ax = axes[2]
    high = statistics["high_E"]
    measures = [m for m in high if m not in ("threshold", "visits above per system")]  # the fractions
    x = np.arange(len(measures))
    for k, label in enumerate(labels):
        entry = {q: [high[m][label][q] for m in measures] for q in ("value", "low", "high")}
        _interval_bars(ax, x + (k - 0.5) * 0.38, 0.38, entry, label, _GROUP_COLOURS[k % 2])
    for i, m in enumerate(measures):
        ax.annotate(
            f"p = {high[m]['p_value']:.3g}", (i, 1.02), ha="center", fontsize=8, xycoords=("data", "axes fraction")
        )
    ax.set_xticks(x, [m.replace(" (", "\n(") for m in measures], fontsize=7)
    ax.set_ylabel(f"fraction above E = {high['threshold']:g}")
    ax.legend(fontsize=8, loc="upper right")
    save_figure(fig, path, title)


def plot_stall(
    time: np.ndarray,
    e: np.ndarray,
    e_d: np.ndarray,
    mu: np.ndarray,
    columns: Sequence[tuple[str, Sequence[int]]],
    window: tuple[float, float],
    path: str | Path,
    eps: float = EPS_STABLE,
    title: str = "",
) -> None:
    """The stall seen close up: (left) E and E_d of the first system of each column group over
    ``window`` (s), (middle) its mu on a log scale with the stable threshold ``eps`` and the stall
    band's edge, (right) the distribution of log10 mu over all samples of each group."""
    t = np.asarray(time, dtype=float).reshape(-1)
    e, e_d, mu = (np.asarray(x, dtype=float).reshape(-1, len(t)) for x in (e, e_d, mu))
    span = (t >= window[0]) & (t <= window[1])
    fig, axes = plt.subplots(1, 3, figsize=(15, 3.6))
    floor = 1e-6
    for k, (label, members) in enumerate(columns):
        b, colour = members[0], _GROUP_COLOURS[k % 2]
        axes[0].plot(t[span], e[b, span], color=colour, lw=0.9, label=f"E, {label} (system {b})")
        axes[0].plot(t[span], e_d[b, span], color=colour, lw=0.9, ls="--", label="E_d")
        axes[1].semilogy(t[span], np.maximum(mu[b, span], floor), color=colour, lw=0.9, label=label)
        pooled = np.log10(np.maximum(mu[list(members)].reshape(-1), floor))
        axes[2].hist(pooled, bins=60, range=(math.log10(floor), 0), color=colour, alpha=0.5, density=True, label=label)
    for ax in axes[1:]:
        line = ax.axhline if ax is axes[1] else ax.axvline
        for level, style in ((eps, "-"), (STALL_BAND, ":")):
            line(level if ax is axes[1] else math.log10(level), color="k", lw=0.7, ls=style)
    axes[0].set_xlabel("time (s)")
    axes[0].set_ylabel("E, E_d")
    axes[0].legend(fontsize=7)
    axes[1].set_xlabel("time (s)")
    axes[1].set_ylabel(f"μ (solid: {eps:g}, dotted: {STALL_BAND:g})")
    axes[1].legend(fontsize=7)
    axes[2].set_xlabel("log10 μ (all samples)")
    axes[2].set_ylabel("density")
    axes[2].legend(fontsize=7)
    save_figure(fig, path, title)


def plot_snapshots(
    frames: Sequence[np.ndarray],
    frame_times: Sequence[float],
    time: np.ndarray,
    com: np.ndarray,
    sites: np.ndarray,
    site_names: Sequence[str],
    path: str | Path,
    colours: Sequence | None = None,
    title: str = "",
) -> None:
    """Figures 13 and 16: rendered snapshots of a behaviour left to right (each with its recent
    fin-tip or foot trails, if frames are given) above a top view of the whole stretch: the
    centre-of-mass path (black) and the site traces, one colour per site (``colours``, e.g. the
    trails' RGBA; matplotlib's cycle by default), with the body's position at each snapshot
    marked. ``time [T]``, ``com [T, 2+]``, ``sites [T, S, 3]``."""
    n = len(frames)
    fig = plt.figure(figsize=(max(8.0, 2.6 * n), 7.5 if n else 4.5))
    grid = fig.add_gridspec(2 if n else 1, max(n, 1), height_ratios=(1, 1.3) if n else (1,))
    for k, (frame, t) in enumerate(zip(frames, frame_times, strict=True)):
        ax = fig.add_subplot(grid[0, k])
        ax.imshow(frame)
        ax.set_title(f"{k + 1}: t = {t:.1f} s", fontsize=9)
        ax.axis("off")
    ax = fig.add_subplot(grid[-1, :])
    t = np.asarray(time, dtype=float)
    com = np.asarray(com, dtype=float)
    sites = np.asarray(sites, dtype=float).reshape(len(t), len(site_names), 3)
    colours = colours or [f"C{s % 10}" for s in range(len(site_names))]
    for s, name in enumerate(site_names):
        ax.plot(sites[:, s, 0], sites[:, s, 1], lw=0.6, color=colours[s], label=name)
    ax.plot(com[:, 0], com[:, 1], "k", lw=1.4, label="centre of mass")
    ax.plot(com[0, 0], com[0, 1], "k*", ms=10, label="start")
    for k, ft in enumerate(frame_times):
        i = int(np.clip(np.searchsorted(t, ft), 0, len(t) - 1))
        ax.plot(com[i, 0], com[i, 1], "ko", ms=5, mfc="w")
        ax.annotate(str(k + 1), (com[i, 0], com[i, 1]), textcoords="offset points", xytext=(5, 5), fontsize=8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(f"top view, t = {t[0]:.1f}-{t[-1]:.1f} s (numbered dots: the snapshots)", fontsize=9)
    save_figure(fig, path, title)


def plot_oscillations(behaviours: Sequence[Oscillations], path: str | Path, title: str = "") -> None:
    """Figure 15: per behaviour (rows), (1) the joint angles and (2) the second signal (fin
    angles; or muscle tensions) against time, and (3) the outputs of CPGs 2..n against CPG 1."""
    fig, axes = plt.subplots(len(behaviours), 3, figsize=(15, 4.4 * len(behaviours)), squeeze=False)
    for r, b in enumerate(behaviours):
        t = np.asarray(b.time, dtype=float)
        a1, a2, a3 = axes[r]
        for k, name in enumerate(b.joint_names):
            a1.plot(t, np.asarray(b.joints)[:, k], lw=0.8, label=name)
        a1.set_ylabel("joint angle (rad)")
        a1.set_title(f"{'AB'[r % 2]}1 {b.label}: joint angles", fontsize=9)
        for k, name in enumerate(b.second_names):
            a2.plot(t, np.asarray(b.second)[:, k], lw=0.8, label=name)
        a2.set_ylabel(b.second_label)
        a2.set_title(f"{'AB'[r % 2]}2 {b.second_label}", fontsize=9)
        for ax, names in ((a1, b.joint_names), (a2, b.second_names)):
            ax.set_xlabel("time (s)")
            ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=min(4, len(names)))
        x = np.asarray(b.cpg_x, dtype=float)
        for j in range(1, x.shape[1]):
            a3.plot(x[:, 0], x[:, j], lw=0.6)
        a3.set_xlabel("CPG 1 output x")
        a3.set_ylabel(f"CPG 2-{x.shape[1]} output x")
        a3.set_aspect("equal", adjustable="datalim")
        a3.set_title(f"{'AB'[r % 2]}3 CPG outputs against CPG 1", fontsize=9)
    save_figure(fig, path, title)


def plot_distance(
    time: np.ndarray,
    position: np.ndarray,
    columns: Sequence[tuple[str, Sequence[int]]],
    path: str | Path,
    title: str = "",
) -> None:
    """The forward distance covered by every system over time ``[T]`` (``position [B, T]``, m),
    one line per system, the systems of each column group (e.g. basic, learning) side by side."""
    t = np.asarray(time, dtype=float).reshape(-1)
    x = np.asarray(position, dtype=float).reshape(-1, len(t))
    fig, axes = plt.subplots(1, len(columns), figsize=(5 * len(columns), 3.2), squeeze=False, sharey=True)
    for c, (label, members) in enumerate(columns):
        ax = axes[0, c]
        for b in members:
            ax.plot(t, x[b], lw=0.9, label=f"system {b}")
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=7)
    axes[0, 0].set_ylabel("distance (m)")
    save_figure(fig, path, title)
