"""The measures of the zoo (:mod:`~neurobody.experiments.zoo`): what a run of centre-of-mass samples
says about a system, the same for every arm (the paper's exploration, the open-loop CPGs, the
best CMA-ES controller), and their intervals over systems.

* :func:`speed_performance`: eqs (24)-(25) computed afterwards from the sampled centre of mass,
  ``E = scale ||v_bar||``, ``tau_E dv_bar/dt = v - v_bar`` (the exploration's own E, for an arm
  that runs no performance block);
* :func:`best_window_speed`: the best net speed over any window of a few CPG periods (what a
  CMA-ES episode's fitness measures, :mod:`~neurobody.experiments.episodes`);
* :func:`net_distance`: the net horizontal displacement over the whole run;
* :func:`arm_summary`: each system's value, their mean and its 95% bootstrap interval over systems
  (:func:`~neurobody.analysis.bootstrap.bootstrap_interval`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from .bootstrap import bootstrap_interval

__all__ = ["arm_summary", "best_window_speed", "net_distance", "speed_performance", "zoo_table"]


def _check_samples(time: np.ndarray, com: np.ndarray) -> None:
    if com.ndim != 3 or com.shape[1] != time.shape[-1] or com.shape[1] < 2:
        raise ValueError(f"com must be [B, T, d] with T = len(time) >= 2, got {com.shape} for {time.shape[-1]} times")


def speed_performance(time: np.ndarray, com: np.ndarray, tau_e: float, scale: float = 1.0) -> np.ndarray:
    """Eqs (24)-(25) from centre-of-mass samples ``com [B, T, d]`` at ``time [T]``: the velocity
    between samples (constant over each interval) low-passed with ``tau_e`` exactly, ``v_bar``
    from 0 at the first sample; returns ``E = scale ||v_bar||`` ``[B, T]``."""
    time, com = np.asarray(time, dtype=float), np.asarray(com, dtype=float)
    _check_samples(time, com)
    if not tau_e > 0:
        raise ValueError(f"tau_e must be > 0, got {tau_e}")
    dt = np.diff(time)
    v = np.diff(com, axis=1) / dt[None, :, None]
    decay = np.exp(-dt / tau_e)
    v_bar = np.zeros_like(com)
    for k in range(len(dt)):
        v_bar[:, k + 1] = decay[k] * v_bar[:, k] + (1 - decay[k]) * v[:, k]
    return scale * np.linalg.norm(v_bar, axis=-1)


def best_window_speed(time: np.ndarray, com: np.ndarray, window: float) -> np.ndarray:
    """The highest net horizontal speed ``|com(t) - com(t - window)| / window`` over the run, per
    system ``[B]`` (``com [B, T, >=2]`` at ``time [T]``; ``window`` s, at least one interval)."""
    time, com = np.asarray(time, dtype=float), np.asarray(com, dtype=float)
    _check_samples(time, com)
    lag = int(round(window / float(np.median(np.diff(time)))))
    if not 1 <= lag < len(time):
        raise ValueError(f"window {window} s must span between one sample interval and the run ({time[-1]:g} s)")
    span = time[lag:] - time[:-lag]
    moved = np.linalg.norm(com[:, lag:, :2] - com[:, :-lag, :2], axis=-1)
    return (moved / span[None]).max(axis=1)


def net_distance(com: np.ndarray) -> np.ndarray:
    """The net horizontal displacement from the first to the last sample, per system ``[B]``."""
    com = np.asarray(com, dtype=float)
    return np.linalg.norm(com[:, -1, :2] - com[:, 0, :2], axis=-1)


def arm_summary(values: Sequence[float], seed: int = 0) -> dict[str, Any]:
    """Each system's value, their mean with its 95% bootstrap interval over systems, and the best."""
    v = np.asarray(values, dtype=float)
    if not len(v):
        raise ValueError("an arm needs at least one system")
    ci = bootstrap_interval(v, seed=seed)
    return {"per_system": v.tolist(), "mean": ci.value, "low": ci.low, "high": ci.high, "max": float(v.max())}


def _cell(s: dict[str, Any] | None, digits: int) -> str:
    if s is None:
        return "-"
    f = f"{{:.{digits}f}}"
    return f"{f.format(s['mean'])} [{f.format(s['low'])}, {f.format(s['high'])}]"


def zoo_table(bodies: Sequence[dict[str, Any]], left_out: dict[str, str]) -> str:
    """The zoo's Markdown table: per body its joints and muscles, then for each arm (explore,
    open loop, CMA-ES) the mean over systems of the best E (eqs 24-25, m/s), of the best speed
    over the common window and of the distance, each with its 95% interval; then the bodies left
    out and why."""
    arms = ("explore", "open_loop", "cma_es")
    head = ["body", "pairs / muscles"] + [f"{m} {a}" for m in ("best E", "best speed", "distance") for a in arms]
    rows = [head, ["---"] * len(head)]
    for b in bodies:
        cells = [b["name"], f"{b['pairs']} / {2 * b['pairs']}"]
        if b.get("failed"):
            cells.append(f"failed: {b['failed']}")
        else:
            for measure, digits in (("best_E", 3), ("best_speed", 3), ("distance", 2)):
                cells += [_cell(b["arms"][a].get(measure), digits) for a in arms]
        rows.append(cells + [""] * (len(head) - len(cells)))
    rows += [[name, "-", f"left out: {why}"] + [""] * (len(head) - 3) for name, why in left_out.items()]
    return "\n".join("| " + " | ".join(r) + " |" for r in rows)
