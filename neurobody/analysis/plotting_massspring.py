"""Figures of the mass-spring's smaller studies (:mod:`neurobody.experiments.wander`,
:mod:`neurobody.experiments.calibrate`)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402

from .plotting import write_figure  # noqa: E402

__all__ = ["plot_calibration_history", "plot_wander"]


def plot_wander(step: torch.Tensor, cells: torch.Tensor, mu: torch.Tensor, title: str, path: Path) -> None:
    """The share of the torus cells each run visited against its phase change per revolution
    (``[R]`` each; a run that never revolved is drawn at 0), coloured by its ``mu``."""
    fig, ax = plt.subplots(figsize=(5.5, 4))
    sc = ax.scatter(torch.nan_to_num(step).numpy(), cells.numpy(), c=mu.numpy(), cmap="viridis", s=14)
    fig.colorbar(sc, label="μ")
    ax.set(xlabel="phase change per revolution (rad)", ylabel="share of the torus cells visited", title=title)
    ax.title.set_fontsize(7)
    write_figure(fig, path, dpi=120)


def plot_calibration_history(history: Sequence[dict], names: Sequence[str], path: Path) -> None:
    """The best and the mean objective of each generation of a calibration fitting ``names``."""
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot([h["best"] for h in history], label="best")
    ax.plot([h["mean"] for h in history], label="generation mean")
    ax.set(xlabel="generation", ylabel="objective", title=f"Calibration of {', '.join(names)}")
    ax.legend()
    write_figure(fig, path, dpi=120)
