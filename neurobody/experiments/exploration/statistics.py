"""The exploration's statistics per system and kind: visits, regions, residence, locks (sections
4.3-4.4, Figure 7)."""

from __future__ import annotations

from collections.abc import Sequence

import torch

from ...analysis import (
    REGIONS,
    Visit,
    find_visits,
    performance_histograms,
    region_statistics,
    residence,
)
from ...architectures import PaperConfig
from ...blocks.constants import EPS_STABLE, PERIOD
from ...recording import Run
from ...simulator import Simulator
from ..massspring import massspring_circuit
from ..runs import DEFAULT_STEPPING, Stepping
from .settings import KINDS, LOCK_PERIODS, WARMUP_PERIODS, kind_and_seed


def _window(rec, i0: int) -> dict[str, torch.Tensor]:
    """The analysed part of the records (after the warm-up), as plain tensors ``[B, T(, d)]``."""
    return {
        "time": rec["time"][:, i0:],
        "mu": rec["controller", "mu"][:, i0:, 0],
        "E_d": rec["controller", "E_d"][:, i0:, 0],
        "z": rec["controller", "z"][:, i0:, 0],
        "E": rec["performance", "E"][:, i0:, 0],
        "phi": rec["phase", "phi"][:, i0:],
    }


def analyse(
    run: Run, seeds: int, eps: float = EPS_STABLE, confirmed: dict[int, bool] | None = None
) -> tuple[list[dict], list[list[Visit]], dict[str, torch.Tensor]]:
    """Per system (sections 4.3-4.4): its visits to the stable regime (``mu < eps``, those begun
    after the warm-up), visit statistics per region, residence, the highest performance, the reflex
    weights' growth and whether exploration stopped for good: the system entered the stable
    regime for the last time at least :data:`LOCK_PERIODS` before the end (or a tenth of the run)
    and, where :func:`confirm_locks` stepped it on (``confirmed``, by batch index), it never left
    in that check either. Its final stay's E against the aspiration levels is kept, so that a
    stay at the aspiration can be told from one below it.

    Returns the per-system summaries, the visits per system and the analysed records.
    """
    rec = run.records
    i0 = int((rec["time"][0] < WARMUP_PERIODS * PERIOD).sum())
    data = _window(rec, i0)
    sample_dt = float(data["time"][0, 1] - data["time"][0, 0])
    observed = data["time"].shape[1] * sample_dt
    w = rec["plasticity", "w"]
    enters, exits = run.events["controller.enter"], run.events["controller.exit"]
    final = run.state["controller"]
    e_end = run.state["performance", "E"][:, 0]
    summaries, visits = [], []
    for b in range(int(rec.batch_size[0])):
        kind, seed = kind_and_seed(b, seeds)
        found = find_visits(data["time"][b], data["mu"][b], data["E"][b], data["phi"][b], eps, system=b)
        vs = [v for v in found if v.start_index > 0]
        visits.append(vs)
        stats = region_statistics(vs, observed)
        res = residence(data["phi"][b], data["mu"][b], data["time"][b], eps)
        t_in, t_out = enters.of(b).time, exits.of(b).time
        last_in, stable_at_end, long_stay = _final_stay(run, b)
        stopped = long_stay and (confirmed is None or confirmed.get(b, True))
        e_d_end = float(final["E_d"][b, 0])
        summaries.append(
            {
                "kind": kind,
                "seed": seed,
                "visits": len(vs),
                "observed_s": observed,
                "regions": {r: _stats_json(stats[r]) for r in REGIONS},
                "residence": {
                    r: {"fraction": res[r].fraction, "stable_fraction": res[r].stable_fraction} for r in REGIONS
                },
                "time_in_A_fraction": res["A"].fraction,
                "stable_time_fraction": float((data["mu"][b] < eps).double().mean()),
                "max_mu": float(data["mu"][b].max()),
                "time_mu_above_0.9_fraction": float((data["mu"][b] > 0.9).double().mean()),
                "max_E": float(data["E"][b].max()),
                "max_E_in_visits": max((v.max_e for v in vs), default=float("nan")),
                "visits_with_max_E_ge_0.9": sum(v.max_e >= 0.9 for v in vs),
                "max_abs_w": float(w[b].abs().max()),
                "final_max_abs_w": float(run.state["plasticity", "w"][b].abs().max()),
                "entries": len(t_in),
                "exits": len(t_out),
                "last_entry_s": last_in,
                "stable_at_end": stable_at_end,
                "final_stay_s": run.t - last_in if stable_at_end else 0.0,
                "final_E": float(e_end[b]),
                "final_E_d": e_d_end,
                "final_E_min": float(final["E_min"][b, 0]) if "E_min" in final.keys() else None,
                "final_stay_at_aspiration": bool(stable_at_end and float(e_end[b]) >= 0.99 * e_d_end),
                "lock_check_left": None if confirmed is None or b not in confirmed else not confirmed[b],
                "stopped_for_good": stopped,
                "locked_fraction_of_run": (run.t - last_in) / run.t if stopped else 0.0,
            }
        )
    return summaries, visits, data


def _final_stay(run: Run, b: int) -> tuple[float | None, bool, bool]:
    """System ``b``'s last entry into the stable regime (``None``: never), whether it is still
    stable at the end, and whether that stay has lasted :data:`LOCK_PERIODS` (or a tenth of the
    run)."""
    t_in, t_out = run.events["controller.enter"].of(b).time, run.events["controller.exit"].of(b).time
    last_in = float(t_in.max()) if len(t_in) else None
    stable_at_end = last_in is not None and (len(t_out) == 0 or float(t_out.max()) < last_in)
    long_stay = stable_at_end and run.t - last_in >= min(LOCK_PERIODS * PERIOD, 0.1 * run.t)
    return last_in, stable_at_end, long_stay


def confirm_locks(
    config: PaperConfig, run: Run, seeds: int, periods: float, stepping: Stepping = DEFAULT_STEPPING
) -> dict[int, bool]:
    """Step the systems that end ``run`` in a stable stay of at least :data:`LOCK_PERIODS` on
    from their final state for ``periods`` CPG periods (one batch, nothing recorded): ``{batch
    index: True}`` for those that never leave the stable regime in that time (a lock for good),
    ``False`` for those that do (a long stay, not a lock)."""
    candidates = [b for b in range(int(run.state.batch_size[0])) if _final_stay(run, b)[2]]
    if not candidates or periods <= 0:
        return {}
    idx = torch.tensor(candidates)
    learning = torch.tensor([float(b >= seeds) for b in candidates], dtype=torch.float64)
    # the phases only set an initial state, which the run's final one replaces
    circuit = massspring_circuit(config.with_(learning=learning), initial_phase=0.0)
    options = {**stepping.options(), "progress": False}
    sim = Simulator(circuit, config.dt, record=["controller.mu"], every=int(options["chunk"]), **options)
    check = sim.run(run.state[idx].clone(), periods * PERIOD, t0=run.t)
    return {int(b): not len(check.events["controller.exit"].of(k).time) for k, b in enumerate(candidates)}


def _stats_json(s) -> dict:
    return {
        "count": s.count,
        "total_duration_s": s.total_duration,
        "mean_duration_s": s.mean_duration,
        "residence_fraction": s.residence_fraction,
    }


def pooled(kind_visits: Sequence[Visit], observed: float) -> dict:
    """The region statistics and performance histogram of all visits of one kind (Figure 7):
    ``stats``, ``histogram`` and their ``json``."""
    stats = region_statistics(kind_visits, observed)
    hist = performance_histograms(kind_visits)
    return {
        "stats": stats,
        "histogram": hist,
        "json": {
            "visits": len(kind_visits),
            "observed_s": observed,
            "regions": {r: _stats_json(stats[r]) for r in REGIONS},
            "histogram": {
                "edges": hist.edges.tolist(),
                "counts": hist.counts.tolist(),
                "durations_s": hist.durations.tolist(),
            },
            "max_E_in_visits": max((v.max_e for v in kind_visits), default=float("nan")),
            "visits_with_max_E_ge_0.9": sum(v.max_e >= 0.9 for v in kind_visits),
        },
    }


def pooled_kinds(visits: list[list[Visit]], data: dict[str, torch.Tensor], seeds: int) -> dict[str, dict]:
    """:func:`pooled` for each kind of system, from :func:`analyse`'s visits and records."""
    observed = data["time"].shape[1] * float(data["time"][0, 1] - data["time"][0, 0])
    return {
        k: pooled([v for b, per in enumerate(visits) if b // seeds == i for v in per], observed * seeds)
        for i, k in enumerate(KINDS)
    }
