"""The mass-spring claims of sections 4.3-4.4 judged from intervals over systems: the mechanism
test, claims (d), (e) and (f).

Every number is a statistic over independently seeded systems with a 95% bootstrap interval (the
systems resampled), every learning-basic difference has a permutation p, and each verdict comes
from an interval (:mod:`neurobody.analysis.verdicts`): "supported" only where the interval of the
difference excludes 0 in the paper's direction, "reversed" where it excludes 0 the other way, else
"not shown". A property every system must have (no basic system locks, mu passes 0.95) is judged
by the share of systems that have it, with its Wilson interval.

The inputs are the per-system summaries of :func:`neurobody.experiments.exploration.analyse`
and, for (f), the Figure 8 sequences of several seeds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..analysis import REGIONS
from ..analysis.bootstrap import bootstrap_interval
from ..analysis.verdicts import combine, compare_measure, paired_measure, rank_orders, share_of_systems

__all__ = [
    "CLAIM_STATEMENTS",
    "SCREEN_HEADER",
    "claim_d",
    "claim_e",
    "claim_f",
    "claims_table",
    "mechanism_test",
    "screen_row",
]

#: What the paper says, claim by claim (the mechanism test is the least the paper needs).
CLAIM_STATEMENTS = {
    "mechanism": "the search goes on (no basic system locks, all regions visited, mu passes 0.95 in every system)"
    " and learning systems spend more time in region A",
    "d": "without learning, visit counts fall in the order A > B > C > D; B and C hold most of the visit time;"
    " A's visits last longer in all than D's",
    "e": "with learning, the system stays longer in region A and reaches E ~ 0.9, which the basic system never does",
    "f": "learning for naturally emerging stable patterns (the natural path) stabilises region A more than"
    " learning directly for A's unstable centre",
}


def _kind(systems: Sequence[dict], kind: str) -> list[dict]:
    return [s for s in systems if s["kind"] == kind]


def _column(systems: Sequence[dict], key) -> np.ndarray:
    return np.array([key(s) for s in systems], dtype=np.float64)


def _region(s: dict, r: str, what: str) -> float:
    return float(s["regions"][r][what])


def _interval(values: np.ndarray, seed: int = 0) -> dict[str, float]:
    i = bootstrap_interval(values, seed=seed)
    return {"value": i.value, "low": i.low, "high": i.high}


def _best_e(s: dict) -> float:
    e = s["max_E_in_visits"]
    return 0.0 if e is None or not math.isfinite(e) else float(e)


def mechanism_test(systems: Sequence[dict]) -> dict[str, Any]:
    """The mechanism test: (1) no basic system locks for good, (2) the basic systems' visits reach
    all four regions (each region visited at least once in all; each region's visits per basic
    system are given with their interval, which for a rarely visited region can touch 0),
    (3) mu passes 0.95 in every system, (4) learning systems spend more time in region A than
    basic ones, read two ways: all the time in quadrant A (``supported``) and Figure 7's measure,
    the time in stable visits to region A (``supported_by_visits``), each a learning-basic
    difference whose interval must exclude 0 upwards (permutation p given)."""
    basic, learning = _kind(systems, "basic"), _kind(systems, "learning")
    explores = share_of_systems("basic systems that keep exploring", [not s["stopped_for_good"] for s in basic])
    per_region = {r: _interval(_column(basic, lambda s, r=r: _region(s, r, "count"))) for r in REGIONS}
    pooled = {r: int(sum(_region(s, r, "count") for s in basic)) for r in REGIONS}
    # an existence claim: a region visited at all; the intervals say how often (a rare region's touches 0)
    regions_ok = all(pooled[r] > 0 for r in REGIONS)
    mu = share_of_systems("systems whose mu passes 0.95", [s["max_mu"] > 0.95 for s in systems])
    time_a = compare_measure(
        "time in quadrant A",
        _column(basic, lambda s: s["time_in_A_fraction"]),
        _column(learning, lambda s: s["time_in_A_fraction"]),
    )
    visits_a = compare_measure(
        "time in stable visits to A",
        _column(basic, lambda s: _region(s, "A", "total_duration_s")),
        _column(learning, lambda s: _region(s, "A", "total_duration_s")),
        _column(basic, lambda s: s["observed_s"]),
        _column(learning, lambda s: s["observed_s"]),
    )
    first = {
        "no_basic_system_locked": explores.verdict,
        "basic_visits_all_four_regions": "supported" if regions_ok else "not shown",
        "mu_above_0.95_in_every_system": mu.verdict,
    }
    met = sum(v == "supported" for v in first.values())
    return {
        "statement": CLAIM_STATEMENTS["mechanism"],
        "criteria": {
            **first,
            "learning_more_time_in_A": time_a.verdict,
            "learning_more_time_in_A_visits": visits_a.verdict,
        },
        "basic_exploring": explores.to_json(),
        "basic_locked_seeds": [s["seed"] for s in basic if s["stopped_for_good"]],
        "basic_visits_per_system": per_region,
        "basic_visits_pooled": pooled,
        "mu_above_0.95": mu.to_json(),
        "time_in_A": time_a.to_json(),
        "time_in_A_visits": visits_a.to_json(),
        "criteria_met": met + (time_a.verdict == "supported"),
        "criteria_met_by_visits": met + (visits_a.verdict == "supported"),
        "verdict": combine([*first.values(), time_a.verdict]),
        "verdict_by_visits": combine([*first.values(), visits_a.verdict]),
        "lines": {
            "basic systems exploring": explores.line(),
            "basic visits in all (A/B/C/D)": " / ".join(str(pooled[r]) for r in REGIONS),
            "basic visits per system (A/B/C/D)": " / ".join(
                f"{per_region[r]['value']:.1f} [{per_region[r]['low']:.1f}, {per_region[r]['high']:.1f}]"
                for r in REGIONS
            ),
            "mu > 0.95": mu.line(),
            "time in quadrant A": time_a.line(),
            "time in stable visits to A": visits_a.line(),
        },
    }


def claim_d(systems: Sequence[dict]) -> dict[str, Any]:
    """(d), the basic systems (section 4.3, Figure 7B-C): per-system paired differences of visit
    counts A - B, B - C, C - D, of visit time (B + C) - (A + D) and A - D, each with its interval
    over systems; the verdict combines them (:func:`~neurobody.analysis.verdicts.combine`). Also the
    visit counts and time per region with intervals and how often each rank order of the counts
    occurs over systems."""
    basic = _kind(systems, "basic")
    counts = np.array([[_region(s, r, "count") for r in REGIONS] for s in basic])
    time = np.array([[_region(s, r, "total_duration_s") for r in REGIONS] for s in basic])
    a, b, c, d = range(4)
    parts = [
        paired_measure("count A - B", counts[:, a] - counts[:, b]),
        paired_measure("count B - C", counts[:, b] - counts[:, c]),
        paired_measure("count C - D", counts[:, c] - counts[:, d]),
        paired_measure("time (B + C) - (A + D) (s)", time[:, b] + time[:, c] - time[:, a] - time[:, d]),
        paired_measure("time A - D (s)", time[:, a] - time[:, d]),
    ]
    orders = rank_orders(counts.tolist())
    return {
        "statement": CLAIM_STATEMENTS["d"],
        "visit_counts_per_system": {r: _interval(counts[:, i]) for i, r in enumerate(REGIONS)},
        "visit_time_per_system_s": {r: _interval(time[:, i]) for i, r in enumerate(REGIONS)},
        "count_rank_orders": orders,
        "parts": {p["name"]: p for p in parts},
        "verdict": combine([p["verdict"] for p in parts]),
        "lines": {
            **{
                p["name"]: f"{p['mean_difference']['value']:.1f} [{p['mean_difference']['low']:.1f},"
                f" {p['mean_difference']['high']:.1f}] per system, p = {p['p_value']:.4f}: {p['verdict']}"
                for p in parts
            },
            "rank orders of the visit counts (systems)": ", ".join(f"{o} {n}" for o, n in list(orders.items())[:4]),
        },
    }


def claim_e(systems: Sequence[dict]) -> dict[str, Any]:
    """(e), learning against basic (section 4.4, Figures 7D-F and 9): the time in quadrant A, the
    A-visit residence, the mean A-visit length (A time over A visits, pooled per group), each
    system's best E in a visit, the share of systems and of visits reaching E >= 0.9. The verdict
    combines the paper's two statements: the A-visit residence (Figure 7's "visit duration", the
    time in A's visits) and the share of visits reaching E >= 0.9 (Figure 9); the others are
    reported beside them."""
    basic, learning = _kind(systems, "basic"), _kind(systems, "learning")

    def measure(name, num, den=None):
        return compare_measure(
            name,
            _column(basic, num),
            _column(learning, num),
            None if den is None else _column(basic, den),
            None if den is None else _column(learning, den),
        )

    measures = [
        measure("time in quadrant A", lambda s: s["time_in_A_fraction"]),
        measure("A-visit residence", lambda s: _region(s, "A", "total_duration_s"), lambda s: s["observed_s"]),
        measure(
            "mean A-visit length (s)",
            lambda s: _region(s, "A", "total_duration_s"),
            lambda s: _region(s, "A", "count"),
        ),
        measure("best E in a visit", _best_e),
        measure("share of systems reaching E >= 0.9", lambda s: float(_best_e(s) >= 0.9)),
        measure("share of visits reaching E >= 0.9", lambda s: s["visits_with_max_E_ge_0.9"], lambda s: s["visits"]),
    ]
    by_name = {m.name: m for m in measures}
    judged = ("A-visit residence", "share of visits reaching E >= 0.9")
    return {
        "statement": CLAIM_STATEMENTS["e"],
        "measures": {m.name: m.to_json() for m in measures},
        "judged_by": list(judged),
        "verdict": combine([by_name[n].verdict for n in judged]),
        "lines": {m.name: f"{m.line()}: {m.verdict}" for m in measures},
    }


def claim_f(runs: Sequence[dict]) -> dict[str, Any]:
    """(f), Figure 8 over independent sequences (one per seed of the grid): the share of the
    landscape's late Poincare points in region A after each learning step, for the direct path
    (sequence A, learning again and again at A's centre) and the natural path (sequence B), each
    a mean over seeds with its interval; the verdict is the paired difference natural - direct at
    the last step (its interval over seeds above 0). ``runs`` are the per-seed dicts of
    :func:`neurobody.experiments.exploration.figure8`."""
    if not runs:
        raise ValueError("claim (f) needs at least one Figure 8 run")

    def shares(name: str) -> np.ndarray:
        return np.array([[st["region_share_late"]["A"] for st in r["sequences"][name]["steps"]] for r in runs])

    direct, natural = shares("A"), shares("B")
    base = np.array([r["base"]["region_share_late"]["A"] for r in runs])
    last = paired_measure("natural - direct, last step", natural[:, -1] - direct[:, -1])
    best = paired_measure("natural's best step - basic landscape", natural.max(axis=1) - base)
    return {
        "statement": CLAIM_STATEMENTS["f"],
        "sequences": len(runs),
        "A_share_basic": _interval(base),
        "A_share_direct_per_step": [_interval(direct[:, k]) for k in range(direct.shape[1])],
        "A_share_natural_per_step": [_interval(natural[:, k]) for k in range(natural.shape[1])],
        "natural_minus_direct_last_step": last,
        "natural_best_minus_basic": best,
        "verdict": last["verdict"],
        "lines": {
            "A share, direct path per step": ", ".join(f"{direct[:, k].mean():.3f}" for k in range(direct.shape[1])),
            "A share, natural path per step": ", ".join(f"{natural[:, k].mean():.3f}" for k in range(natural.shape[1])),
            "natural - direct at the last step": _show_paired(last),
            "natural's best - basic landscape": _show_paired(best),
        },
    }


def _show_paired(p: dict) -> str:
    m = p["mean_difference"]
    return f"{m['value']:.3f} [{m['low']:.3f}, {m['high']:.3f}], p = {p['p_value']:.4f}: {p['verdict']}"


def claims_table(claims: dict[str, dict]) -> str:
    """The claims as a Markdown table: claim, the paper's statement, the measured numbers with
    their intervals, the verdict (the mechanism with both readings of its fourth criterion)."""
    rows = ["| claim | the paper | measured (95% intervals over systems) | verdict |", "| --- | --- | --- | --- |"]
    for name, c in claims.items():
        numbers = "<br>".join(f"{k}: {v}" for k, v in c["lines"].items())
        verdict = c["verdict"]
        if name == "mechanism":
            verdict = (
                f"{verdict} ({c['criteria_met']} of 4); by A visits: {c['verdict_by_visits']}"
                f" ({c['criteria_met_by_visits']} of 4)"
            )
        label = "mechanism" if name == "mechanism" else f"({name})"
        rows.append(f"| {label} | {c['statement']} | {numbers} | {verdict} |")
    return "\n".join(rows)


#: The columns of :func:`screen_row`.
SCREEN_HEADER = (
    "| study | unsourced departures | basic exploring | regions (basic visits per system A/B/C/D) | mu > 0.95"
    " | time in quadrant A, learning - basic | time in A visits, learning - basic | mechanism | (d) | (e) |\n"
    "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |"
)


def screen_row(label: str, unsourced: Sequence[str], claims: dict[str, dict]) -> str:
    """One row of a screen table (:data:`SCREEN_HEADER`): a study's mechanism criteria with their
    numbers, and the verdicts of the mechanism (both readings of its fourth criterion), (d), (e)."""
    m = claims["mechanism"]
    c = m["criteria"]

    def diff(measure: dict) -> str:
        d = measure["difference"]
        return f"{d['value']:+.3f} [{d['low']:+.3f}, {d['high']:+.3f}], p = {measure['p_value']:.4f}"

    regions = " / ".join(f"{m['basic_visits_per_system'][r]['value']:.1f}" for r in REGIONS)
    explore = m["basic_exploring"]
    mu = m["mu_above_0.95"]
    cells = [
        label,
        ", ".join(unsourced) or "none",
        f"{explore['count']}/{explore['systems']}: {c['no_basic_system_locked']}",
        f"{regions}: {c['basic_visits_all_four_regions']}",
        f"{mu['count']}/{mu['systems']}: {c['mu_above_0.95_in_every_system']}",
        f"{diff(m['time_in_A'])}: {c['learning_more_time_in_A']}",
        f"{diff(m['time_in_A_visits'])}: {c['learning_more_time_in_A_visits']}",
        f"{m['verdict']} ({m['criteria_met']}/4); by visits {m['verdict_by_visits']} ({m['criteria_met_by_visits']}/4)",
        claims["d"]["verdict"],
        claims["e"]["verdict"],
    ]
    return "| " + " | ".join(cells) + " |"
