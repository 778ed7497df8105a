"""Figures 6, 7 and 9 of the exploration study."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np

from ...analysis import (
    stable_points,
)
from ...analysis.plotting import (
    plot_epoch_time_course,
    plot_landscape_sequences,
    plot_performance_histograms,
    plot_region_bars,
    plot_visits_map,
)
from ...blocks.constants import PERIOD
from .settings import KINDS, ExplorationStudy, kind_and_seed


# -- figures 6-9 ----------------------------------------------------------------------------------
def _thin(points: np.ndarray, values: np.ndarray, most: int = 60000) -> tuple[np.ndarray, np.ndarray]:
    """At most ``most`` evenly spaced points, so the scatter plots stay light."""
    step = max(1, len(points) // most)
    return points[::step], values[::step]


def _plot_epochs(study: ExplorationStudy, path: Path) -> None:
    """Figure 6: a window around the first three visits of one system (at most 400 periods)."""
    b, data = study.figure6_system, study.data
    t = data["time"][b]
    vs = study.visits[b][:3]
    margin, longest = 4 * PERIOD, 400 * PERIOD
    t0 = max(float(t[0]), vs[0].start - margin) if vs else float(t[0])
    t1 = min(float(t[-1]), (vs[-1].end + margin) if vs else t0 + longest, t0 + longest)
    sel = (t >= t0) & (t <= t1)
    kind, seed = kind_and_seed(b, study.seeds)
    plot_epoch_time_course(
        t[sel].numpy(),
        data["mu"][b][sel].numpy(),
        data["E"][b][sel].numpy(),
        data["E_d"][b][sel].numpy(),
        data["z"][b][sel].numpy(),
        data["phi"][b][sel].numpy(),
        path,
        eps=study.config["eps_stable"],
        title=f"Figure 6: epochs of chaotic search, {kind} system, seed {seed}\n{study.note or ''}",
    )


def _plot_maps(study: ExplorationStudy, kind: str, out: Path) -> None:
    """Figures 7A/D and 9 for one kind of system (all its seeds pooled)."""
    k, seeds, data = KINDS.index(kind), study.seeds, study.data
    rows = slice(k * seeds, (k + 1) * seeds)
    pts, vals = stable_points(data["phi"][rows], data["mu"][rows], data["E"][rows], study.config["eps_stable"])
    pts, vals = _thin(pts.numpy(), vals.numpy())
    vs = [v for per in study.visits[rows] for v in per]
    # the square maps are narrower than the other figures: their title wraps shorter
    note = textwrap.fill((study.note or "").replace("\n", " "), 72)
    tag = f"{kind} system, {seeds} seed(s) x {study.periods:g} periods\n{note}"
    plot_visits_map(pts, out / f"fig7_{kind}_points.png", colour_by="region", title=f"Figure 7: stable points, {tag}")
    plot_visits_map(
        pts, out / f"fig9_{kind}_points.png", values=vals, title=f"Figure 9: stable points by performance, {tag}"
    )
    plot_visits_map(vs, out / f"fig9_{kind}_maxima.png", title=f"Figure 9: the maximum of each visit, {tag}")
    plot_visits_map(
        pts,
        out / f"fig9_{kind}_zoom.png",
        values=vals,
        maxima=vs,
        extent=(-math.pi, 0.0, -math.pi, 0.0),
        title=f"Figure 9: 3rd quadrant (region A), {tag}",
    )


def plot_exploration_figures(study: ExplorationStudy, out: Path) -> None:
    """Figures 6-9 of an :func:`exploration_study` computed in this process, into ``out``:

    * ``fig6_epochs.png``: mu, E and E_d, z and the phases around a few visits of one system;
    * ``fig7_{basic,learning}_points.png`` (the points visited in the stable regime, coloured by
      region), ``fig7_region_bars.png`` (visit duration and count per region),
      ``fig7_performance_histograms.png`` (visits per bin of their highest performance);
    * ``fig9_{basic,learning}_points.png`` (visited points coloured by performance),
      ``fig9_{basic,learning}_maxima.png`` (the highest point of each visit) and
      ``fig9_{basic,learning}_zoom.png`` (the 3rd quadrant, region A, magnified);
    * ``fig8_landscapes.png`` (when the study ran Figure 8): one row per sequence, the basic
      landscape S first."""
    if study.data is None:
        raise ValueError("a loaded ExplorationStudy holds no records: plot one computed in this process")
    out = Path(out)
    _plot_epochs(study, out / "fig6_epochs.png")
    for kind in KINDS:
        _plot_maps(study, kind, out)
    tag = f"{study.seeds} seed(s) x {study.periods:g} periods per kind\n{study.note or ''}"
    basic, learning = study.pooled["basic"], study.pooled["learning"]
    plot_region_bars(basic["stats"], learning["stats"], out / "fig7_region_bars.png", title=tag)
    plot_performance_histograms(
        basic["histogram"], learning["histogram"], out / "fig7_performance_histograms.png", title=tag
    )
    if study.landscapes is not None:
        f8 = study.figure8
        plot_landscape_sequences(
            study.landscapes,
            out / "fig8_landscapes.png",
            f"Figure 8: {f8['grid']}x{f8['grid']} grid, {f8['revolutions']:g} revolutions,"
            f" learning {f8['learn_periods']:g} periods per step; A: for region A's centre, B: natural patterns",
        )
