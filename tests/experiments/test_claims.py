"""The claims' statistics: verdicts from intervals (supported / reversed / not shown), shares with
Wilson intervals, rank orders, the sign-flip test, and the mechanism test and claims (d)-(f) on
hand-made per-system tables whose answers are known."""

from __future__ import annotations

import numpy as np
import pytest

from neurobody.analysis.bootstrap import Interval
from neurobody.analysis.verdicts import (
    combine,
    compare_measure,
    paired_measure,
    rank_orders,
    share_of_systems,
    sign_flip_p,
    verdict,
    wilson_interval,
)
from neurobody.experiments.claims import claim_d, claim_e, claim_f, claims_table, mechanism_test


def test_verdict_from_an_interval_and_a_test():
    assert verdict(Interval(0.2, 0.1, 0.3)) == "supported"
    assert verdict(Interval(-0.2, -0.3, -0.1)) == "reversed"
    assert verdict(Interval(0.1, -0.1, 0.3)) == "not shown"
    assert verdict(Interval(-0.2, -0.3, -0.1), direction=-1) == "supported"
    assert verdict(Interval(0.2, 0.1, 0.3), p_value=0.2) == "not shown"  # the test must agree
    assert verdict(Interval(float("nan"), float("nan"), float("nan"))) == "not shown"
    assert combine(["supported", "supported"]) == "supported"
    assert combine(["supported", "not shown"]) == "not shown"
    assert combine(["supported", "reversed", "not shown"]) == "reversed"
    with pytest.raises(ValueError, match="direction"):
        verdict(Interval(0, 0, 0), direction=0)
    with pytest.raises(ValueError, match="unknown verdicts"):
        combine(["maybe"])


def test_identical_groups_give_no_verdict():
    rng = np.random.default_rng(3)
    a = rng.normal(0.3, 0.05, 16)
    m = compare_measure("x", a, a.copy())
    assert m.comparison.p_value > 0.95 and m.comparison.difference.low <= 0 <= m.comparison.difference.high
    assert m.verdict == "not shown"
    shifted = compare_measure("x", a, a + 0.2)
    assert shifted.verdict == "supported" and shifted.comparison.p_value < 0.001
    assert compare_measure("x", a + 0.2, a).verdict == "reversed"


def test_sign_flip_and_paired_measures():
    d = np.full(12, 0.5)
    assert sign_flip_p(d) < 0.001  # all twelve the same sign: 2 of 4096 flips as extreme
    mixed = np.array([1.0, -1.0] * 6)
    assert sign_flip_p(mixed) == 1.0
    p = paired_measure("d", d)
    assert p["verdict"] == "supported" and p["mean_difference"]["value"] == pytest.approx(0.5)
    assert paired_measure("d", mixed)["verdict"] == "not shown"
    with pytest.raises(ValueError, match="finite"):
        sign_flip_p([1.0, float("nan")])


def test_wilson_interval_and_shares():
    i = wilson_interval(16, 16)
    assert i.value == 1.0 and i.high == 1.0 and 0.75 < i.low < 0.85  # about 0.806
    assert wilson_interval(0, 10).low == pytest.approx(0.0, abs=1e-12) and wilson_interval(5, 10).low == pytest.approx(
        0.2366, abs=1e-3
    )
    s = share_of_systems("x", [True, True, False])
    assert s.count == 2 and s.verdict == "not shown" and share_of_systems("x", [True] * 4).verdict == "supported"
    with pytest.raises(ValueError, match="count"):
        wilson_interval(3, 2)


def test_rank_orders():
    counts = [[5, 3, 2, 1], [5, 3, 2, 1], [1, 2, 3, 4], [2, 2, 1, 0]]
    assert rank_orders(counts) == {"A>B>C>D": 2, "D>C>B>A": 1, "A=B>C>D": 1}


def _system(kind: str, seed: int, counts, durations, time_in_a: float, best: float, high: int, locked=False):
    regions = {
        r: {"count": c, "total_duration_s": d, "mean_duration_s": d / c if c else float("nan")}
        for r, c, d in zip("ABCD", counts, durations, strict=True)
    }
    return {
        "kind": kind,
        "seed": seed,
        "regions": regions,
        "observed_s": 10_000.0,
        "time_in_A_fraction": time_in_a,
        "max_E_in_visits": best,
        "visits_with_max_E_ge_0.9": high,
        "visits": sum(counts),
        "stopped_for_good": locked,
        "max_mu": 0.99,
    }


def _table(learning_gain: float, noise: int = 0):
    """Eight basic systems visiting A > B > C > D, B and C longest, and eight learning ones
    spending ``learning_gain`` more of the time in A with longer A visits reaching E 0.95."""
    rng = np.random.default_rng(noise)
    systems = []
    for k in range(8):
        j = rng.uniform(0.9, 1.1)
        systems.append(_system("basic", k, [40, 30, 20, 10], [400 * j, 3000, 2000, 100], 0.05 * j, 0.8 * j, 0))
    for k in range(8):
        j = rng.uniform(0.9, 1.1)
        a = 400 * j + learning_gain * 10_000
        best = 0.95 if learning_gain else 0.8 * j
        systems.append(
            _system(
                "learning",
                k,
                [40, 30, 20, 10],
                [a, 3000, 2000, 100],
                0.05 * j + learning_gain,
                best,
                3 * (learning_gain > 0),
            )
        )
    return systems


def test_claims_on_hand_made_tables():
    systems = _table(0.1)
    mech = mechanism_test(systems)
    assert mech["criteria_met"] == 4 and mech["verdict"] == "supported" and mech["verdict_by_visits"] == "supported"
    d = claim_d(systems)
    assert d["verdict"] == "supported" and d["count_rank_orders"] == {"A>B>C>D": 8}
    e = claim_e(systems)
    assert e["verdict"] == "supported"
    assert e["measures"]["share of systems reaching E >= 0.9"]["learning"]["value"] == 1.0
    # no effect of learning: (e) not shown, the mechanism misses its fourth criterion
    flat = _table(0.0, noise=1)
    assert claim_e(flat)["verdict"] == "not shown" and mechanism_test(flat)["criteria_met"] == 3
    # a locked basic system fails the first criterion
    flat[0]["stopped_for_good"] = True
    locked = mechanism_test(flat)
    assert locked["criteria"]["no_basic_system_locked"] == "not shown" and locked["basic_locked_seeds"] == [0]
    # the order D > C > B > A reverses (d)
    for s in systems:
        if s["kind"] == "basic":
            for r, c in zip("ABCD", [10, 20, 30, 40], strict=True):
                s["regions"][r]["count"] = c
    assert claim_d(systems)["verdict"] == "reversed"
    table = claims_table({"mechanism": mech, "d": d, "e": e})
    assert table.count("\n") == 4 and "| (e) |" in table and "supported (4 of 4)" in table


def _fig8(direct, natural, base=0.1):
    def steps(shares):
        return [{"region_share_late": {"A": s}} for s in shares]

    return {
        "base": {"region_share_late": {"A": base}},
        "sequences": {"A": {"steps": steps(direct)}, "B": {"steps": steps(natural)}},
    }


def test_claim_f_over_seeds():
    rng = np.random.default_rng(0)
    runs = [_fig8([0.1, 0.1 + rng.uniform(0, 0.02)], [0.3, 0.5 + rng.uniform(0, 0.05)]) for _ in range(8)]
    f = claim_f(runs)
    assert f["verdict"] == "supported" and f["sequences"] == 8
    assert f["A_share_natural_per_step"][1]["low"] > f["A_share_direct_per_step"][1]["high"]
    same = [_fig8([0.2, 0.3 + 0.01 * k], [0.2, 0.3 + 0.01 * ((k * 5) % 8)]) for k in range(8)]
    assert claim_f(same)["verdict"] == "not shown"
    with pytest.raises(ValueError, match="at least one"):
        claim_f([])
