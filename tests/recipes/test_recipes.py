"""The mass-spring recipes end to end at a tiny size (eager, a coarse step, a few periods): they
write their figures and a summary whose numbers come from the runs (the long runs are the
recipes' job, not the tests')."""

from __future__ import annotations

import importlib
import json
import math
from pathlib import Path

import pytest

from neurobody.blocks.constants import PERIOD
from neurobody.experiments import ExplorationStudy, LandscapeStudy
from neurobody.experiments.metrics import read_csv_series
from tests.helpers import RECIPES

STEPPING = ["--dt", "0.05", "--stepping", "eager", "--no-progress"]


@pytest.fixture
def recipe(monkeypatch):
    monkeypatch.syspath_prepend(str(RECIPES))
    return importlib.import_module


def _is_png(path: Path) -> bool:
    return path.stat().st_size > 1000 and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_exploration_recipe_writes_figures_6_to_9_and_its_claims(recipe, tmp_path):
    explore = recipe("massspring_explore")
    summary = explore.main(["--out", str(tmp_path / "ex"), "--quick"] + STEPPING)
    saved = json.loads((tmp_path / "ex" / "summary.json").read_text())
    assert set(saved["claims"]) == {"mechanism", "d", "e", "f"}
    mechanism = saved["claims"]["mechanism"]
    criteria = mechanism["criteria"]
    first = [
        criteria[k]
        for k in ("no_basic_system_locked", "basic_visits_all_four_regions", "mu_above_0.95_in_every_system")
    ]
    assert mechanism["criteria_met"] == sum(v == "supported" for v in first + [criteria["learning_more_time_in_A"]])
    # the two readings of the fourth criterion differ only in it
    assert mechanism["time_in_A_visits"] == saved["claims"]["e"]["measures"]["A-visit residence"]
    for claim in saved["claims"].values():
        assert claim["verdict"] in ("supported", "reversed", "not shown") and claim["statement"] and claim["lines"]
    # every learning-basic measure carries its interval and its permutation p
    for m in saved["claims"]["e"]["measures"].values():
        assert set(m) >= {"basic", "learning", "difference", "p_value", "verdict"}
        assert m["difference"]["low"] <= m["difference"]["value"] <= m["difference"]["high"]
    assert saved["claims"]["f"]["sequences"] == 2
    # the table a user reads: one row per claim, the paper's statement, numbers, verdict
    table = (tmp_path / "ex" / "claims.md").read_text()
    assert (
        table == saved["table"] + "\n" and table.count("\n| ") == 5
    )  # the rule under the header, then a row per claim
    for label in ("mechanism", "(d)", "(e)", "(f)"):
        assert f"| {label} |" in table
    # the default is the two-level aspiration of the authors' simulator: no departure without a source
    assert saved["configuration"] == "authors_aspiration"
    assert saved["departures"]["aspiration"]["source"] == "authors' simulator"
    assert all(d["source"] != "none" for d in saved["departures"].values())
    assert saved["exploration"]["steps"] == round(30 * PERIOD / 0.05)
    pngs = sorted(p.name for p in (tmp_path / "ex").glob("*.png"))
    assert len(pngs) >= 4 and all(_is_png(tmp_path / "ex" / p) for p in pngs)
    assert summary["claims"].keys() == saved["claims"].keys()
    assert saved["seed"] == 0  # the seed of the initial phases, so the run can be made again
    loaded = ExplorationStudy.load(tmp_path / "ex" / "summary.json")
    assert loaded.to_json() == saved and loaded.claims["d"] == saved["claims"]["d"]
    assert loaded.figure8["grid"] == 2 and loaded.visits is None  # the figures' data is not saved
    # a finished study judged again gives the same claims
    again = explore.main(["--analyse", str(tmp_path / "ex"), "--quick"] + STEPPING)
    assert again["claims"]["e"] == saved["claims"]["e"] and again["claims"]["mechanism"] == mechanism
    # a screen table over finished studies: one row per study
    screen = recipe("massspring_screen").main(
        [str(tmp_path / "ex"), "--labels", "quick", "--lock-check", "10", "--stepping", "eager", "--no-progress"]
    )
    assert screen.count("\n| quick | none |") == 1 and screen.startswith("| study |")
    # the scalar series went to the CSV logger too, unthinned at this size
    steps, values = read_csv_series(tmp_path / "ex" / "logs" / "exploration", "E/basic_0")
    assert steps == sorted(steps) and max(values) == pytest.approx(saved["systems"][0]["max_E"], rel=1e-12)
    # E_d through the same run: the waves scored on the run's map and on another one given
    (report,) = recipe("massspring_aspiration").main([str(tmp_path / "ex"), "--map", "0.2:[[0,0],[1,1],[2,2],[3,3]]"])
    own, other = report["maps"]
    assert own["variance"] == 0.4 and len(own["wave_scores"]) == 2 and 0 < max(own["wave_scores"]) <= 1.0
    assert other["centers"][0] == [0.0, 0.0] and other["ed_needed"] == pytest.approx(
        max(other["wave_scores"]) / 0.413, rel=1e-3
    )


@pytest.mark.slow
def test_landscape_recipe_measures_lyapunov_exponents_against_mu(recipe, tmp_path):
    landscape = recipe("massspring_landscape")
    tiny = ["--grid", "2", "--revolutions", "3", "--mu", "0,1", "--fig3-runs", "1", "--fig3-revolutions", "3"]
    summary = landscape.main(
        ["--out", str(tmp_path / "land"), "--lyapunov-periods", "2", "--seed", "3"] + tiny + STEPPING
    )
    assert summary["seed"] == 3
    lam = summary["figure3"]["lyapunov_per_s"]
    assert set(lam) == {"0", "1"} and all(math.isfinite(v) for vs in lam.values() for v in vs)
    assert _is_png(tmp_path / "land" / "fig3_poincare_mu.png") and _is_png(tmp_path / "land" / "fig4_landscape.png")
    loaded = LandscapeStudy.load(tmp_path / "land" / "summary.json")
    assert loaded.to_json() == json.loads((tmp_path / "land" / "summary.json").read_text())
    assert loaded.figure4.grid == 2 and loaded.figure4.converged_runs == summary["figure4"]["converged_runs"]
    assert loaded.figure3.lyapunov_per_s == lam
