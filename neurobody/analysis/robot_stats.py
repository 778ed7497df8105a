"""The statistics of a robot exploration (Shim & Husbands 2015, sections 4.5-4.6, Figures 11-16):
each system's visits, the behaviours replayed, and the seed statistics with their printed lines
and Markdown tables.

A robot exploration's batch is half basic systems (reflex learning off), half learning ones
(:func:`kinds`); its records are the exploration's samples (``time``, ``performance.E``,
``controller.mu``, ``controller.E_d``, ``phase.phi``, ``body.com_pos``). A visit counts when it
lasts at least one CPG period (:func:`robot_visits`): a shorter stay in the stable regime
(``mu < 0.001``, eq 8) has not held a pattern.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from tensordict import TensorDict

from ..blocks.constants import EPS_STABLE
from .locomotion import (
    LimbVisit,
    limb_phases,
    limb_visits,
    path_metrics,
    performance_bins,
    seed_statistics,
    stall_diagnosis,
)

__all__ = [
    "Behaviour",
    "Replay",
    "behaviour_summary",
    "choose_behaviours",
    "exploration_statistics",
    "kinds",
    "robot_visits",
    "statistics_lines",
    "statistics_tables",
]


@dataclass(frozen=True)
class Behaviour:
    """A moment of one system to replay: its highest performance in a visit (or overall).

    Attributes:
        system: the batch element.
        time: the simulated time of the moment (s).
        e: its performance E (eqs 24-25).
        visit: the visit it lies in (``None``: outside the stable regime).
    """

    system: int
    time: float
    e: float
    visit: LimbVisit | None


@dataclass
class Replay:
    """A stretch of one system run again from a checkpoint with every control step recorded.

    Attributes:
        time: the control steps' times ``[T]`` (s).
        com: the centre of mass ``[T, 3]``.
        cpg_x: the CPG outputs ``[T, n]``.
        ib: the muscle tensions ``[T, n]`` (the body's Ib signal, eq 4).
        sites: the traced sites' positions ``[T, sites, 3]``.
        joints: the muscles' joint angles ``[T, n]`` (rad).
        second: the robot's second joints' angles ``[T, k]`` (rad).
        joint_names: the muscles' joints.
        frames: the rendered frames.
        frame_times: their times (s).
        render_error: why no frame was rendered (``None``: rendered, or not asked).
        deviation: the largest difference of E from the exploration's at their common samples
            (0: the replay retraced it).
    """

    time: np.ndarray
    com: np.ndarray
    cpg_x: np.ndarray
    ib: np.ndarray
    sites: np.ndarray
    joints: np.ndarray
    second: np.ndarray
    joint_names: list[str]
    frames: list[np.ndarray]
    frame_times: list[float]
    render_error: str | None
    deviation: float


def kinds(seeds: int) -> list[tuple[str, range]]:
    """The kinds of system of a batch of ``seeds``: the first half basic, the second learning."""
    half = seeds // 2
    return [("basic", range(half)), ("learning", range(half, seeds))]


def robot_visits(
    records: TensorDict, limb_muscles: tuple[int, ...], period: float, eps: float = EPS_STABLE
) -> list[list[LimbVisit]]:
    """Each system's visits (``mu < eps``) of at least one CPG period (a shorter one has not held
    a pattern), with the limb phases of the limbs whose first muscles are ``limb_muscles``."""
    limbs = limb_phases(records["phase", "phi"], limb_muscles)
    out = []
    for b in range(records.batch_size[0]):
        found = limb_visits(
            records["time"][b], records["controller", "mu"][b], records["performance", "E"][b], limbs[b], eps, system=b
        )
        out.append([v for v in found if v.duration >= period])
    return out


def choose_behaviours(visits: list[list[LimbVisit]], records: TensorDict) -> tuple[Behaviour, Behaviour]:
    """The best behaviour (the highest E of any visit) and a medium one (a visit whose highest E
    is nearest half of that, from another system where there is one); without visits, the
    highest E of each system's record instead."""
    flat = [v for vs in visits for v in vs]
    if flat:
        candidates = [Behaviour(v.system, v.time_at_max, v.max_e, v) for v in flat]
    else:
        e = records["performance", "E"][..., 0]
        k = e.argmax(dim=1)
        candidates = [Behaviour(b, float(records["time"][b, k[b]]), float(e[b, k[b]]), None) for b in range(e.shape[0])]
    best = max(candidates, key=lambda c: c.e)
    others = [c for c in candidates if c.system != best.system] or [c for c in candidates if c is not best] or [best]
    medium = min(others, key=lambda c: abs(c.e - best.e / 2))
    return best, medium


def behaviour_summary(behaviour: Behaviour, replay: Replay, records: TensorDict, period: float, learning) -> dict:
    """A replayed behaviour in words: its system and kind, E, the replayed window's path
    (:func:`~neurobody.analysis.locomotion.path_metrics`), the replay's deviation and, inside a
    visit, the visit and its path."""
    window = path_metrics(replay.time, replay.com[:, :2], period)
    out = {
        "system": behaviour.system,
        "learning": bool(learning[behaviour.system] > 0),
        "E": behaviour.e,
        "time_s": behaviour.time,
        "in_stable_regime": behaviour.visit is not None,
        "window_s": [float(replay.time[0]), float(replay.time[-1])],
        "window_path": asdict(window),
        "replay_max_abs_E_difference": replay.deviation,
    }
    if behaviour.visit is not None:
        v = behaviour.visit
        t = records["time"][v.system, v.start_index : v.stop_index].numpy()
        com = records["body", "com_pos"][v.system, v.start_index : v.stop_index, :2].numpy()
        visit = {k: getattr(v, k) for k in ("start", "duration", "max_e", "mean_e", "phi_at_max", "open")}
        out["visit"] = visit | {"path": asdict(path_metrics(t, com, period)) if len(t) > 1 else None}
    return out


def exploration_statistics(
    records: TensorDict, visits: list[list[LimbVisit]], period: float, eps: float = EPS_STABLE
) -> tuple[dict, dict]:
    """:func:`~neurobody.analysis.locomotion.seed_statistics` and each kind's
    :func:`~neurobody.analysis.locomotion.stall_diagnosis` of an exploration."""
    of_kind = kinds(records.batch_size[0])
    e = records["performance", "E"][..., 0].numpy()
    statistics = seed_statistics(visits, e, of_kind, performance_bins([v for vs in visits for v in vs]))
    t, e_d, mu = records["time"][0].numpy(), records["controller", "E_d"].numpy(), records["controller", "mu"].numpy()
    # the first 5 periods (E's build-up) left out, or fewer in a record too short to keep one
    transient = min(5.0, max(0.0, (t[-1] - t[0]) / period - 1.0))
    stall = {
        label: stall_diagnosis(t, e[m], e_d[m, ..., 0], mu[m, ..., 0], period, eps=eps, transient=transient)
        for label, m in of_kind
    }
    return statistics, stall


def statistics_lines(statistics: dict, stall: dict) -> list[str]:
    """The printed summary of :func:`exploration_statistics`: each E > 0.6 measure basic against
    learning with its 95% interval and p-value, and each kind's stall diagnosis."""
    high = statistics["high_E"]
    lines = []
    for name, c in high.items():
        if name == "threshold":
            continue
        a, b, d = c["basic"], c["learning"], c["difference"]
        lines.append(
            f"  E > {high['threshold']:g}, {name}: basic {a['value']:.3g} [{a['low']:.3g}, {a['high']:.3g}], "
            f"learning {b['value']:.3g} [{b['low']:.3g}, {b['high']:.3g}], difference {d['value']:.3g} "
            f"[{d['low']:.3g}, {d['high']:.3g}], permutation p = {c['p_value']:.3g}"
        )
    for label, s in stall.items():
        f = s["mu_fraction"]
        lines.append(
            f"  stall, {label}: ripple +-{s['ripple']['median']:.3f} (median per period), E/E_d median "
            f"{s['E_over_Ed']['median']:.3f}, E_d / peak E {s['Ed_over_peak_E']['median']:.3f}; time stable "
            f"{f['stable']:.3f}, in {s['band'][0]:g} <= mu < {s['band'][1]:g} {f['stall_band']:.3f}, "
            f"exploring {f['exploring']:.3f}"
        )
    return lines


def statistics_tables(statistics: dict, stall: dict) -> str:
    """:func:`statistics_lines` as Markdown tables (what ``statistics.md`` holds): the E > 0.6
    measures, Figure 11's histograms with their 95% intervals, and the stall diagnosis."""

    def cell(c: dict[str, Any]) -> str:
        return f"{c['value']:.3g} [{c['low']:.3g}, {c['high']:.3g}]"

    high = statistics["high_E"]
    out = [f"| E > {high['threshold']:g} | basic | learning | learning - basic | p |", "|---|---|---|---|---|"]
    for name, c in high.items():
        if name != "threshold":
            cells = [cell(c["basic"]), cell(c["learning"]), cell(c["difference"]), f"{c['p_value']:.3g}"]
            out.append(f"| {name} | " + " | ".join(cells) + " |")
    bins = statistics["bins"][:-1]
    names = list(statistics["histograms"])
    out += ["", "| visits per bin of max E | " + " | ".join(f"{b:.1f}" for b in bins) + " |"]
    out.append("|---|" + "---|" * len(bins))
    for what, label in (("counts", ""), ("durations_s", ", duration (s)")):
        for kind in names:
            h = statistics["histograms"][kind][what]
            cells = [f"{v:.0f} [{lo:.0f}, {hi:.0f}]" for v, lo, hi in zip(h["value"], h["low"], h["high"], strict=True)]
            out.append(f"| {kind}{label} | " + " | ".join(cells) + " |")
    eps, band = next(iter(stall.values()))["band"] if stall else (0.001, 0.05)
    out += [
        "",
        f"| stall | ripple (median, p10-p90) | E/E_d median | time E >= E_d | E_d / peak E | mu < {eps:.3g} |"
        f" {eps:.3g} <= mu < {band:g} | mu >= {band:g} |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for kind, d in stall.items():
        r, f = d["ripple"], d["mu_fraction"]
        out.append(
            f"| {kind} | +-{r['median']:.3f} ({r['p10']:.3f}-{r['p90']:.3f}) | {d['E_over_Ed']['median']:.3f} |"
            f" {d['E_over_Ed']['fraction_at_or_above_1']:.3f} | {d['Ed_over_peak_E']['median']:.3f} |"
            f" {f['stable']:.3f} | {f['stall_band']:.3f} | {f['exploring']:.3f} |"
        )
    return "\n".join(out) + "\n"
