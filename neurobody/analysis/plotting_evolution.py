"""The figure of the evolutionary baseline (:mod:`neurobody.experiments.evolution`): CMA-ES and
the exploration on the same axes, best-so-far performance against simulated time (median and
interquartile band over the runs), and the limb phase patterns of the gaits each search found."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .plotting import PI_TICKS, save_figure  # noqa: E402

__all__ = ["GaitPoints", "SearchCurve", "best_so_far_on_grid", "plot_search_comparison"]


@dataclass
class SearchCurve:
    """One search's best-so-far performance.

    Attributes:
        label: the legend's text.
        time: the times ``[T]`` (s) at which ``best`` is given (increasing).
        best: each run's best E so far ``[R, T]`` (``-inf`` before its first measurement).
        colour: a matplotlib colour.
        dotted: draw the median only, dotted (a variant of another curve).
    """

    label: str
    time: np.ndarray
    best: np.ndarray
    colour: str
    dotted: bool = False


@dataclass
class GaitPoints:
    """The limb phase differences ``[M, L - 1]`` (rad) and performances ``[M]`` of the gaits one
    search found."""

    label: str
    phases: np.ndarray
    e: np.ndarray
    colour: str


def best_so_far_on_grid(time: np.ndarray, best: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """``best [R, T]`` (a step function of ``time [T]``, each value holding from its time on) at
    the times ``grid [G]``: ``[R, G]``, NaN before the first time."""
    idx = np.searchsorted(np.asarray(time), np.asarray(grid), side="right") - 1
    out = np.where(idx[None] >= 0, np.asarray(best)[:, np.clip(idx, 0, None)], np.nan)
    return np.where(np.isfinite(out), out, np.nan)


def plot_search_comparison(
    curves: Sequence[SearchCurve],
    gaits: Sequence[GaitPoints],
    budget: float,
    thresholds: Sequence[float],
    limb_names: Sequence[str],
    path: str | Path,
    title: str = "",
) -> None:
    """Left: each search's best-so-far E against simulated time per run (median, and the
    interquartile band of the runs), the thresholds dashed. Right: the gaits' first two limb phase
    differences (against limb 1), coloured by search, sized by E."""
    fig, (ax, ax_g) = plt.subplots(1, 2, figsize=(12, 4.8), gridspec_kw={"width_ratios": [1.6, 1]})
    grid = np.linspace(0.0, budget, 400)
    for c in curves:
        on_grid = best_so_far_on_grid(c.time, c.best, grid)
        seen = np.isfinite(on_grid).any(axis=0)
        if not seen.any():
            ax.plot([], [], color=c.colour, ls=":" if c.dotted else "-", label=f"{c.label} (nothing)")
            continue
        # a run not yet measured (or without a stable visit yet) has reached nothing: E = 0
        filled = np.nan_to_num(on_grid[:, seen], nan=0.0)
        q25, q50, q75 = np.percentile(filled, [25, 50, 75], axis=0)
        ax.plot(
            grid[seen], q50, color=c.colour, ls=":" if c.dotted else "-", lw=1.2 if c.dotted else 1.8, label=c.label
        )
        if not c.dotted:
            ax.fill_between(grid[seen], q25, q75, color=c.colour, alpha=0.2, lw=0)
    for th in thresholds:
        ax.axhline(th, color="0.5", ls="--", lw=0.8)
    ax.set_xlim(0, budget)
    ax.set_xlabel("simulated time per run (s; CMA-ES: all its episodes)")
    ax.set_ylabel("best E so far (median, quartiles)")
    ax.legend(fontsize=7, loc="lower right")
    for g in gaits:
        if len(g.phases):
            p = np.asarray(g.phases)
            size = 8 + 30 * np.clip(np.asarray(g.e), 0, 1.5)
            y = p[:, 1] if p.shape[1] > 1 else np.zeros(len(p))
            ax_g.scatter(p[:, 0], y, s=size, color=g.colour, alpha=0.5, label=f"{g.label} ({len(p)})")
        else:
            ax_g.scatter([], [], color=g.colour, label=f"{g.label} (none)")
    ax_g.set_xlim(-math.pi, math.pi)
    ax_g.set_ylim(-math.pi, math.pi)
    ax_g.set_xticks(*PI_TICKS)
    ax_g.set_yticks(*PI_TICKS)
    names = list(limb_names)
    ax_g.set_xlabel(f"phase of {names[1]} against {names[0]} (rad)")
    ax_g.set_ylabel(f"phase of {names[2]} against {names[0]} (rad)" if len(names) > 2 else "")
    ax_g.set_title("gaits found (good candidates; stable visits)", fontsize=9)
    ax_g.legend(fontsize=7, loc="upper right")
    save_figure(fig, path, title)
