"""The robot studies over seeds: bootstrap intervals and the permutation test, Figure 11's
histograms with intervals and the E > 0.6 claim (sections 4.5-4.6), the stall diagnosis, and the
second low-pass on the speed performance (the stall fix)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from bodies.swimmer import swimmer_body
from neurobody.analysis.bootstrap import bootstrap_interval, bootstrap_sums, compare_groups
from neurobody.analysis.locomotion import LimbVisit, seed_statistics, stall_diagnosis
from neurobody.architectures import PaperConfig, paper_circuit
from neurobody.blocks import SpeedPerformance
from neurobody.body import HeldBody
from tests.helpers import RECIPES

F64 = torch.float64


# -- bootstrap and permutation test --------------------------------------------------------------


def test_identical_systems_give_a_zero_width_interval():
    i = bootstrap_interval([0.25] * 16)
    assert (i.value, i.low, i.high) == (0.25, 0.25, 0.25)
    total, low, high = bootstrap_sums(np.tile([[1.0, 0.0, 3.0]], (16, 1)))
    assert total.tolist() == low.tolist() == high.tolist() == [16.0, 0.0, 48.0]


def test_the_interval_of_a_mean_has_the_normal_width():
    x = np.random.default_rng(1).normal(2.0, 1.0, size=400)
    i = bootstrap_interval(x)
    half = 1.96 * x.std() / math.sqrt(len(x))
    assert i.value == pytest.approx(x.mean()) and i.low < i.value < i.high
    assert (i.high - i.low) / 2 == pytest.approx(half, rel=0.1)


def test_a_ratio_of_sums_pools_the_systems():
    # 1 of 2 visits above in one system, 0 of 6 in another: 1/8 of the visits, not the mean 1/4
    assert bootstrap_interval([1.0, 0.0], [2.0, 6.0]).value == pytest.approx(0.125)
    assert math.isnan(bootstrap_interval([0.0, 0.0], [0.0, 0.0]).value)


def test_a_known_difference_is_detected_and_no_difference_is_not():
    c = compare_groups(np.zeros(16), np.ones(16))
    assert (c.a.value, c.b.value, c.difference.value) == (0.0, 1.0, 1.0)
    assert (c.difference.low, c.difference.high) == (1.0, 1.0)
    assert c.p_value < 1e-3  # only 2 of C(32, 16) relabellings are as extreme
    x = np.random.default_rng(2).random(16)
    same = compare_groups(x, x.copy())
    assert same.difference.value == 0.0 and same.p_value == 1.0
    assert same.difference.low < 0 < same.difference.high


def test_bad_samples_are_named():
    with pytest.raises(ValueError, match="one value per system"):
        bootstrap_interval([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="den finite and >= 0"):
        bootstrap_interval([1.0], [-1.0])
    with pytest.raises(ValueError, match="level"):
        bootstrap_interval([1.0], level=1.5)
    with pytest.raises(ValueError, match="systems, bins"):
        bootstrap_sums(np.ones(3))


# -- Figure 11 over seeds and the claim ----------------------------------------------------------


def _visit(system: int, max_e: float, duration: float) -> LimbVisit:
    return LimbVisit(system, 0.0, duration, max_e, max_e, 0.0, (0.0, 0.0), (0.0, 0.0), False, 0, 1)


def test_seed_statistics_histograms_and_the_claim():
    # two basic systems with low visits; two learning ones, one with a high visit
    visits = [
        [_visit(0, 0.15, 2.0)],
        [_visit(1, 0.35, 4.0), _visit(1, 0.15, 1.0)],
        [_visit(2, 0.75, 10.0)],
        [_visit(3, 0.45, 3.0)],
    ]
    e = np.array([[0.1, 0.1], [0.3, 0.3], [0.7, 0.5], [0.4, 0.4]])
    edges = np.arange(0.0, 1.05, 0.1)
    s = seed_statistics(visits, e, [("basic", [0, 1]), ("learning", [2, 3])], edges)
    assert s["systems"] == {"basic": 2, "learning": 2}
    basic, learning = s["histograms"]["basic"], s["histograms"]["learning"]
    assert basic["counts"]["value"][1] == 2 and basic["counts"]["value"][3] == 1 and sum(basic["counts"]["value"]) == 3
    assert learning["durations_s"]["value"][7] == 10.0 and sum(learning["durations_s"]["value"]) == 13.0
    high = s["high_E"]
    assert high["threshold"] == 0.6
    assert high["systems with a visit above"]["learning"]["value"] == 0.5
    assert high["systems with a visit above"]["basic"]["value"] == 0.0
    assert high["visits above (fraction of visits)"]["learning"]["value"] == 0.5
    assert high["visits above per system"]["difference"]["value"] == 0.5
    assert high["time above (fraction of all samples)"]["learning"]["value"] == 0.25
    assert 0 < high["systems with a visit above"]["p_value"] <= 1
    json.dumps(s)  # JSON-able
    with pytest.raises(ValueError, match="one row per system"):
        seed_statistics(visits, e[:3], [("basic", [0, 1]), ("learning", [2, 3])], edges)


def test_stall_diagnosis_of_a_known_ripple():
    period, dt = 2.0, 0.1
    t = np.arange(0.0, 60.0, dt)
    e = 1.0 + 0.2 * np.sin(2 * np.pi * t / period)  # +-20% per period
    e_d = np.full_like(t, 1.1)  # E is above it a third of each period
    mu = np.where(t < 30.0, 0.01, 0.0005)  # half the time in the stall band, half stable
    s = stall_diagnosis(t, e[None], e_d[None], mu[None], period, transient=0.0)
    assert s["ripple"]["median"] == pytest.approx(0.2, abs=0.005)
    assert s["Ed_over_peak_E"]["median"] == pytest.approx(1.1 / 1.2, abs=0.005)
    assert s["E_over_Ed"]["fraction_at_or_above_1"] == pytest.approx(1 / 3, abs=0.02)
    assert s["mu_fraction"] == {"stable": 0.5, "stall_band": 0.5, "exploring": 0.0}
    with pytest.raises(ValueError, match="shorter than the transient"):
        stall_diagnosis(t[:10], e[None, :10], e_d[None, :10], mu[None, :10], period)


# -- the stall fix: a second low-pass on E -------------------------------------------------------


def test_the_stroke_filter_follows_its_equation():
    scale = torch.tensor([2.0, 0.5], dtype=F64)
    v_mean = torch.tensor([[0.3, 0.4], [1.0, 0.0]], dtype=F64)
    v, e = torch.tensor([[1.0, 1.0], [0.0, 2.0]], dtype=F64), torch.tensor([[0.2], [0.9]], dtype=F64)
    perf = SpeedPerformance(dim=2, tau_e=4.0, scale=scale, tau_stroke=1.5)
    d = perf.derivative({"v_mean": v_mean, "E": e}, {"com_vel": v})
    speed = (scale * v_mean.norm(dim=1)).unsqueeze(-1)  # eq (25): 1.0 and 0.5
    torch.testing.assert_close(d["E"], (speed - e) / 1.5)  # tau_stroke dE/dt = scale ||v_bar|| - E
    torch.testing.assert_close(d["v_mean"], (v - v_mean) / 4.0)  # eq (24) unchanged
    assert perf.state_output({"v_mean": v_mean, "E": e})["E"] is e
    assert (perf.initial_state(2, F64, torch.device("cpu"))["E"] == 0).all()
    printed = SpeedPerformance(dim=2, scale=scale)
    assert [p.name for p in printed.state_ports] == ["v_mean"]
    torch.testing.assert_close(printed.state_output({"v_mean": v_mean})["E"], speed)
    with pytest.raises(ValueError, match="tau_stroke"):
        SpeedPerformance(tau_stroke=0.0)


def test_the_stroke_filter_is_a_departure_in_periods():
    config = PaperConfig(performance="speed", tau=0.2, period=1.6, stroke_filter=1.0)
    circuit = paper_circuit(HeldBody.like(swimmer_body(batch=1)), config)
    assert float(circuit.blocks["performance"].tau_stroke) == pytest.approx(1.6)
    assert config.departures()["stroke_filter"] == {"printed": None, "used": 1.0, "source": "none"}
    assert "stroke_filter" not in PaperConfig().departures()
    assert PaperConfig().stroke_filter is None
    for bad in (PaperConfig(stroke_filter=1.0), config.with_(stroke_filter=0.0)):
        with pytest.raises(ValueError, match="stroke_filter"):
            paper_circuit(HeldBody.like(swimmer_body(batch=1)), bad)


# -- the recipe at a tiny size -------------------------------------------------------------------


@pytest.mark.slow
def test_recipe_summary_holds_the_statistics(tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(RECIPES))
    module = __import__("swimmer_explore")
    out = tmp_path / "swim"
    args = ["--out", str(out), "--seeds", "2", "--duration", "3", "--checkpoint", "1", "--window", "1"]
    args += ["--speed-scale", "27", "--no-video", "--stepping", "eager", "--stroke-filter", "1"]
    summary = module.main(args)
    assert summary["config"]["stroke_filter"] == 1.0 and summary["settings"]["stroke_filter"] == 1.0
    high = summary["seed_statistics"]["high_E"]
    assert set(high) == {
        "threshold",
        "systems with a visit above",
        "visits above (fraction of visits)",
        "visits above per system",
        "time above (fraction of all samples)",
    }
    assert set(summary["stall"]) == {"basic", "learning"}
    assert sum(summary["stall"]["basic"]["mu_fraction"].values()) == pytest.approx(1.0)
    for name in ("fig11_histograms_ci.png", "stall.png"):
        assert (out / name).stat().st_size > 0
    tables = (out / "statistics.md").read_text()
    assert "| visits above per system |" in tables and "| learning, duration (s) |" in tables
    module.main(["--analyse", str(out)])  # the statistics computed again from the saved records
    again = json.loads((out / "statistics.json").read_text())
    saved = json.loads((out / "summary.json").read_text())
    assert again == {"seed_statistics": saved["seed_statistics"], "stall": saved["stall"]}
    assert (out / "statistics.md").read_text() == tables
    with pytest.raises(SystemExit):
        module.main(["--stroke-filter", "-1", "--out", str(tmp_path / "bad")])
