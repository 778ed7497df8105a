"""Figures of the paper from recorded runs (matplotlib, no display needed)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402

__all__ = ["plot_landscape", "plot_poincare_vs_parameter"]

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
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_poincare_vs_parameter(
    parameter: np.ndarray, phi: np.ndarray, path: str | Path, label: str = "μ", title: str = ""
) -> None:
    """Figure 3: the phases of CPG 2 and 3 at CPG 1's zero crossings, in (0, 2π), against a
    control parameter (one point per crossing after the transient)."""
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for ax, j, name in ((axes[0], 0, "φ12"), (axes[1], 1, "φ13")):
        ax.scatter(parameter, np.mod(phi[:, j], 2 * math.pi), s=0.5, c="k", alpha=0.5, linewidths=0)
        ax.set_ylim(0, 2 * math.pi)
        ax.set_ylabel(f"{name} (rad)")
    axes[1].set_xlabel(label)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
