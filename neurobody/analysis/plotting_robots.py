"""The figures of a robot exploration (Shim & Husbands 2015, sections 4.5-4.6, Figures 11-16),
drawn with :mod:`neurobody.analysis.plotting_locomotion`'s plots from what an exploration keeps
(:class:`ExplorationFigures`): ``time_courses.png`` (E, E_d and mu of every system),
``fig11_limb_phases.png`` (limb phase differences at each stabilisation coloured by performance,
visit count and duration per performance bin, basic against learning), ``fig12_visits.png`` (the
highest performance of each visit over time; the visited phases superposed), the snapshot figure
(Figure 13's for the swimmer, Figure 16's for the quadruped: the best behaviour's snapshots with
trails and its top view), ``fig15_oscillations.png`` (joint angles, fin angles or muscle tensions
and CPG outputs of a high and a medium performer), ``fig11_histograms_ci.png`` and ``stall.png``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict

from .locomotion import LimbVisit, limb_phases
from .plotting_locomotion import (
    ExplorationGroup,
    Oscillations,
    plot_histogram_intervals,
    plot_limb_phase_exploration,
    plot_oscillations,
    plot_snapshots,
    plot_stall,
    plot_time_courses,
    plot_visit_performance,
)
from .robot_stats import Behaviour, Replay, kinds

__all__ = [
    "TRAIL_COLOURS",
    "ExplorationFigures",
    "exploration_group",
    "kind_columns",
    "oscillations",
    "plot_exploration_figures",
    "plot_exploration_statistics",
    "trail_colours",
]

#: The colours of the traced sites' trails, in turn.
TRAIL_COLOURS = ((0.9, 0.1, 0.1, 1), (0.1, 0.6, 0.1, 1), (0.1, 0.2, 0.9, 1), (0.8, 0.5, 0.0, 1))


def trail_colours(n: int) -> list[tuple[float, ...]]:
    """The colours of ``n`` trails (:data:`TRAIL_COLOURS` in turn)."""
    return [TRAIL_COLOURS[s % len(TRAIL_COLOURS)] for s in range(n)]


def kind_columns(seeds: int) -> list[tuple[str, range]]:
    """The figures' columns of a batch of ``seeds``: its kinds
    (:func:`~neurobody.analysis.robot_stats.kinds`), basic and with reflex learning."""
    labels = {"basic": "basic", "learning": "with reflex learning"}
    return [(labels[kind], members) for kind, members in kinds(seeds)]


@dataclass
class ExplorationFigures:
    """What :func:`plot_exploration_figures` draws of one exploration.

    Attributes:
        records: the exploration's samples.
        visits: each system's visits.
        columns: the figures' columns: a label and the systems of each kind.
        tag: the robot, its time scale and performance scale, for the titles.
        period: the CPG period T (s).
        limb_muscles: each limb's first muscle (Figure 11's limbs).
        sites: the traced sites (fin tips, feet).
        second_joints: Figure 15's second panel's joints (empty: the muscle tensions).
        muscle_names: the body's muscles.
        snapshot_figure: the snapshot figure's file name.
        snapshots: snapshots in it.
        best, medium: the behaviours replayed.
        top, mid: their replays (``top`` rendered).
        best_kind: ``"basic"`` or ``"learning"``.
        statistics: the seed statistics (:func:`~neurobody.analysis.robot_stats.exploration_statistics`).
    """

    records: TensorDict
    visits: list[list[LimbVisit]]
    columns: list[tuple[str, range]]
    tag: str
    period: float
    limb_muscles: tuple[int, ...]
    sites: tuple[str, ...]
    second_joints: tuple[str, ...]
    muscle_names: list[str]
    snapshot_figure: str
    snapshots: int
    best: Behaviour
    medium: Behaviour
    top: Replay
    mid: Replay
    best_kind: str
    statistics: dict


def oscillations(
    replay: Replay, label: str, period: float, second_joints: Sequence[str], muscle_names: list[str]
) -> Oscillations:
    """Figure 15's signals over the last three periods of a replay: the passive ``second_joints``
    in the second panel, or (none) the muscle tensions of eq 4."""
    t = replay.time
    keep = t >= t[-1] - 3 * period
    if second_joints:
        second, names, what = replay.second, list(second_joints), "passive fin angle (rad)"
    else:
        second, names, what = replay.ib, muscle_names, "muscle tension S^Ib (eq 4)"
    return Oscillations(
        label=label,
        time=t[keep],
        joints=replay.joints[keep],
        joint_names=replay.joint_names,
        second=second[keep],
        second_names=names,
        second_label=what,
        cpg_x=replay.cpg_x[keep],
    )


def exploration_group(
    label: str, members: Sequence[int], visits: list[list[LimbVisit]], records: TensorDict, limb_muscles
) -> ExplorationGroup:
    """Figure 11's data for some systems: their visits, and the limb phases and E of the samples
    inside those visits (at most about 20000, evenly thinned)."""
    chosen = [v for b in members for v in visits[b]]
    limbs = limb_phases(records["phase", "phi"], limb_muscles)
    e = records["performance", "E"][..., 0]
    spans = [(v.system, slice(v.start_index, v.stop_index)) for v in chosen]
    points = torch.cat([limbs[b, s] for b, s in spans]) if spans else torch.zeros(0, limbs.shape[-1])
    values = torch.cat([e[b, s] for b, s in spans]) if spans else torch.zeros(0)
    thin = max(1, len(values) // 20000)
    return ExplorationGroup(label, chosen, points[::thin].numpy(), values[::thin].numpy())


def plot_exploration_statistics(records: TensorDict, statistics: dict, period: float, out: Path, tag: str) -> None:
    """``fig11_histograms_ci.png`` (:func:`~neurobody.analysis.plotting_locomotion.plot_histogram_intervals`)
    and ``stall.png`` (:func:`~neurobody.analysis.plotting_locomotion.plot_stall` over ten
    periods from the middle of the run) into ``out``."""
    plot_histogram_intervals(statistics, out / "fig11_histograms_ci.png", title=f"Figure 11 over seeds: {tag}")
    t = records["time"][0].numpy()
    middle = 0.5 * (t[0] + t[-1])
    plot_stall(
        t,
        records["performance", "E"].numpy(),
        records["controller", "E_d"].numpy(),
        records["controller", "mu"].numpy(),
        kinds(records.batch_size[0]),
        (middle, middle + 10 * period),
        out / "stall.png",
        title=f"E, E_d and μ close up: {tag}",
    )


def plot_exploration_figures(f: ExplorationFigures, out: str | Path) -> None:
    """Every figure of one exploration (the module docstring) into ``out``."""
    out = Path(out)
    records, visits, tag, period = f.records, f.visits, f.tag, f.period
    t = records["time"][0].numpy()
    plot_time_courses(
        t,
        records["performance", "E"].numpy(),
        records["controller", "E_d"].numpy(),
        records["controller", "mu"].numpy(),
        f.columns,
        out / "time_courses.png",
        title=tag,
    )
    groups = [exploration_group(label, list(members), visits, records, f.limb_muscles) for label, members in f.columns]
    plot_limb_phase_exploration(groups, out / "fig11_limb_phases.png", title=f"Figure 11: {tag}")
    plot_visit_performance(groups, float(t[-1]), out / "fig12_visits.png", title=f"Figure 12: {tag}")
    top, mid, best, medium = f.top, f.mid, f.best, f.medium
    frames = top.frames
    picks = np.linspace(0, len(frames) - 1, min(f.snapshots, len(frames))).round().astype(int) if frames else []
    plot_snapshots(
        [frames[i] for i in picks],
        [top.frame_times[i] for i in picks],
        top.time,
        top.com,
        top.sites,
        list(f.sites),
        out / f.snapshot_figure,
        colours=trail_colours(len(f.sites)),
        title=f"best behaviour: system {best.system} ({f.best_kind}), E = {best.e:.2f}; {tag}",
    )
    high = f"high performer (system {best.system}, E = {best.e:.2f})"
    middling = f"medium performer (system {medium.system}, E = {medium.e:.2f})"
    plot_oscillations(
        [
            oscillations(top, high, period, f.second_joints, f.muscle_names),
            oscillations(mid, middling, period, f.second_joints, f.muscle_names),
        ],
        out / "fig15_oscillations.png",
        title=f"Figure 15: {tag}",
    )
    plot_exploration_statistics(records, f.statistics, period, out, tag)
