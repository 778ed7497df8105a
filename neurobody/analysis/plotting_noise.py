"""The figure of the noise study (:mod:`neurobody.experiments.noise`): a measure of each kind of
system against the noise level, a point per seed set with its interval over systems."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .plotting import save_figure  # noqa: E402

__all__ = ["plot_noise_levels"]

#: per panel, per series label, per level, per seed set: (value, low, high)
Panels = Mapping[str, Mapping[str, Sequence[Sequence[tuple[float, float, float]]]]]


def plot_noise_levels(levels: Sequence[float], panels: Panels, path: str | Path, title: str = "") -> None:
    """One panel per measure: each series (e.g. basic, learning) against the noise level (an
    evenly spaced axis labelled by level), a point with its interval per seed set, side by side."""
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.6), squeeze=False)
    x = np.arange(len(levels), dtype=np.float64)
    for ax, (name, series) in zip(axes[0], panels.items(), strict=True):
        for k, (label, per_level) in enumerate(series.items()):
            sets = len(per_level[0])
            for j in range(sets):
                v = np.array([per_level[i][j] for i in range(len(levels))], dtype=np.float64)
                shift = 0.08 * (k * sets + j) - 0.04 * (len(series) * sets - 1)
                ax.errorbar(
                    x + shift,
                    v[:, 0],
                    yerr=[v[:, 0] - v[:, 1], v[:, 2] - v[:, 0]],
                    fmt="o" if k == 0 else "s",
                    color=f"C{k}",
                    alpha=1.0 - 0.4 * j / max(sets - 1, 1),
                    capsize=2,
                    label=label if j == 0 else None,
                )
        ax.set_xticks(x, [f"{lv:g}" for lv in levels])
        ax.set_xlabel("noise level (stationary std)")
        ax.set_title(name, fontsize=9)
        ax.legend(fontsize=7)
    save_figure(fig, path, title)
