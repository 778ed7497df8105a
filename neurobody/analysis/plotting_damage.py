"""Figures of re-adaptation after damage (:mod:`neurobody.experiments.damage`): the performance E
and the bifurcation parameter mu (eq 9) across the damage, and the limb phase differences
(Figure 11's) of the gait before and after it."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .plotting import PI_TICKS, save_figure  # noqa: E402

__all__ = ["DamageTraces", "plot_damage_limb_phases", "plot_damage_time_courses"]

_LIMB_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple")


@dataclass
class DamageTraces:
    """What the damage figures draw, one row per system.

    Attributes:
        time: the sample times ``[T]`` (s).
        e_smooth: the performance E averaged over one CPG period ``[B, T]``.
        mu: the bifurcation parameter ``[B, T]``.
        limbs: the limb phase differences ``[B, T, L - 1]`` (rad).
        stable: the samples in the stable regime (mu < 0.001) ``[B, T]``.
        t_damage: the time of the damage (s).
        recovery: each system's recovery time after the damage (s, ``None``: none) and target E.
        old_gait, new_gait: each system's limb phase differences before and after (``None``: none).
        limb_names: the limbs (limb 1 is the reference of the phase differences).
    """

    time: np.ndarray
    e_smooth: np.ndarray
    mu: np.ndarray
    limbs: np.ndarray
    stable: np.ndarray
    t_damage: float
    recovery: Sequence[tuple[float | None, float]]
    old_gait: Sequence[Sequence[float] | None]
    new_gait: Sequence[Sequence[float] | None]
    limb_names: Sequence[str]


def plot_damage_time_courses(
    traces: DamageTraces, columns: Sequence[tuple[str, Sequence[int]]], path: str | Path, title: str = ""
) -> None:
    """E (period-averaged, with each system's recovery target and recovery time marked) and mu of
    every system of each column group, the damage time as a vertical line."""
    tr = traces
    fig, axes = plt.subplots(2, len(columns), figsize=(6.5 * len(columns), 6), squeeze=False, sharex=True)
    colours = plt.get_cmap("tab10")
    for c, (label, members) in enumerate(columns):
        ax_e, ax_mu = axes[0, c], axes[1, c]
        for k, b in enumerate(members):
            colour = colours(k % 10)
            ax_e.plot(tr.time, tr.e_smooth[b], color=colour, lw=0.6, label=f"system {b}")
            ax_mu.semilogy(tr.time, np.maximum(tr.mu[b], 1e-6), color=colour, lw=0.5)
            rec, target = tr.recovery[b]
            if rec is not None:
                ax_e.plot(tr.t_damage + rec, target, "o", color=colour, ms=4, mec="k", mew=0.5)
        for ax in (ax_e, ax_mu):
            ax.axvline(tr.t_damage, color="k", ls="--", lw=1)
        ax_e.set_title(f"{label}: E over one period (dots: recovered)", fontsize=9)
        ax_e.set_ylabel("E")
        ax_mu.axhline(1e-3, color="0.5", lw=0.8, ls=":")
        ax_mu.set_ylabel("μ (dotted: stable below)")
        ax_mu.set_xlabel("time (s); dashed: the damage")
        ax_e.legend(fontsize=6, ncol=2, loc="upper left")
    save_figure(fig, path, title)


def plot_damage_limb_phases(
    traces: DamageTraces,
    columns: Sequence[tuple[str, Sequence[int]]],
    shown: int,
    path: str | Path,
    title: str = "",
) -> None:
    """Top: system ``shown``'s limb phase differences over time (stable samples dark, the others
    faint) across the damage. Below, one panel per column group: each system's old gait (open
    circles) and new gait (filled), one row per system, one colour per limb."""
    tr = traces
    n_limbs = tr.limbs.shape[-1]
    fig = plt.figure(figsize=(6.5 * len(columns), 8))
    grid = fig.add_gridspec(2, len(columns), height_ratios=(1, 1.3))
    top = fig.add_subplot(grid[0, :])
    step = max(1, len(tr.time) // 20000)
    for j in range(n_limbs):
        colour = _LIMB_COLOURS[j % len(_LIMB_COLOURS)]
        t, phi, stable = tr.time[::step], tr.limbs[shown, ::step, j], tr.stable[shown, ::step]
        top.plot(t[~stable], phi[~stable], ".", color=colour, ms=0.5, alpha=0.15)
        top.plot(t[stable], phi[stable], ".", color=colour, ms=1.2, label=f"φ 1-{j + 2} ({tr.limb_names[j + 1]})")
    top.axvline(tr.t_damage, color="k", ls="--", lw=1)
    top.set_yticks(*PI_TICKS)
    top.set_ylim(-np.pi, np.pi)
    top.set_xlabel("time (s); dashed: the damage")
    top.set_ylabel("limb phase difference")
    top.set_title(f"system {shown}: limb phases against {tr.limb_names[0]} (dark: stable, μ < 0.001)", fontsize=9)
    top.legend(fontsize=7, loc="upper left", markerscale=6)
    for c, (label, members) in enumerate(columns):
        ax = fig.add_subplot(grid[1, c])
        for row, b in enumerate(members):
            for j in range(n_limbs):
                colour = _LIMB_COLOURS[j % len(_LIMB_COLOURS)]
                y = row + (j - (n_limbs - 1) / 2) * 0.2
                old, new = tr.old_gait[b], tr.new_gait[b]
                if old is not None:
                    ax.plot(old[j], y, "o", mfc="none", mec=colour, ms=6)
                if new is not None:
                    ax.plot(new[j], y, "o", color=colour, ms=4)
        ax.set_yticks(range(len(members)), [f"system {b}" for b in members], fontsize=7)
        ax.set_xticks(*PI_TICKS)
        ax.set_xlim(-np.pi, np.pi)
        ax.invert_yaxis()
        ax.grid(axis="x", color="0.9")
        ax.set_xlabel("limb phase difference (open: before the damage, filled: after)")
        ax.set_title(label, fontsize=9)
    save_figure(fig, path, title)
