"""The zoo's figures (:mod:`~neurobody.experiments.zoo`): a strip of a behaviour's frames, and the
three arms' best speeds on every body with their intervals over systems."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .plotting import save_figure  # noqa: E402

__all__ = ["ARM_COLOURS", "plot_frame_strip", "plot_zoo_arms"]

#: The arms' labels and colours, in the table's order.
ARM_COLOURS = {"explore": "tab:red", "open_loop": "tab:gray", "cma_es": "tab:green"}


def plot_frame_strip(frames: Sequence[np.ndarray], times: Sequence[float], path: str | Path, title: str) -> None:
    """``frames`` side by side (each titled with its time), saved to ``path``."""
    if not len(frames):
        raise ValueError("no frame to draw")
    fig, axes = plt.subplots(1, len(frames), figsize=(2.2 * len(frames), 2.0), squeeze=False)
    for ax, frame, t in zip(axes[0], frames, times, strict=True):
        ax.imshow(frame)
        ax.set_title(f"t = {t:.1f} s", fontsize=8)
        ax.axis("off")
    save_figure(fig, path, title)


def plot_zoo_arms(bodies: Sequence[dict[str, Any]], measure: str, path: str | Path, title: str) -> None:
    """Each body's mean ``measure`` (``"best_speed"``, ``"best_E"``, ``"distance"``) per arm with
    its 95% interval over systems (bars: the mean; dots: the systems), on a log scale, since the
    bodies' speeds span orders of magnitude."""
    done = [b for b in bodies if not b.get("failed")]
    if not done:
        raise ValueError("no body with results to draw")
    fig, ax = plt.subplots(figsize=(1.2 + 1.1 * len(done), 3.4))
    width = 0.8 / len(ARM_COLOURS)
    for k, (arm, colour) in enumerate(ARM_COLOURS.items()):
        x = np.arange(len(done)) + (k - 1) * width
        s = [b["arms"][arm][measure] for b in done]
        mean = np.array([v["mean"] for v in s])
        err = np.abs(np.array([[v["mean"] - v["low"], v["high"] - v["mean"]] for v in s]).T)
        ax.bar(x, mean, width, yerr=err, color=colour, alpha=0.6, label=arm.replace("_", " "), capsize=2)
        for xi, v in zip(x, s, strict=True):
            ax.plot(np.full(len(v["per_system"]), xi), v["per_system"], ".", color=colour, markersize=3)
    ax.set_xticks(np.arange(len(done)), [b["name"] for b in done], rotation=30, ha="right", fontsize=8)
    ax.set_yscale("log")
    ax.set_ylabel(measure.replace("_", " "))
    ax.legend(fontsize=7)
    save_figure(fig, path, title)
