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

RECIPES = Path(__file__).resolve().parents[1] / "recipes"
STEPPING = ["--dt", "0.05", "--eager", "--no-progress"]


@pytest.fixture
def recipe(monkeypatch):
    monkeypatch.syspath_prepend(str(RECIPES))
    return importlib.import_module


def _is_png(path: Path) -> bool:
    return path.stat().st_size > 1000 and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_exploration_recipe_writes_figures_6_to_9_and_its_claims(recipe, tmp_path):
    explore = recipe("massspring_explore")
    tiny = ["--periods", "6", "--seeds", "1", "--every", "10"]
    tiny += ["--fig8-grid", "2", "--fig8-revolutions", "3", "--fig8-learn", "2", "--fig8-steps", "1"]
    summary = explore.main(["--out", str(tmp_path / "ex")] + tiny + STEPPING)
    saved = json.loads((tmp_path / "ex" / "summary.json").read_text())
    assert set(saved["claims"]) == {"mechanism", "d", "e", "f"}
    mechanism = saved["claims"]["mechanism"]
    assert mechanism["criteria_met"] == sum(
        mechanism[k]
        for k in (
            "no_basic_system_locked",
            "basic_visits_all_four_regions",
            "mu_above_0.95_in_every_system",
            "learning_more_time_in_A",
        )
    )
    # the two readings of the fourth criterion differ only in it
    assert mechanism["A_visit_residence_learning"] == saved["claims"]["e"]["A_visit_residence_learning"]
    assert mechanism["supported_by_visits"] == (
        mechanism["criteria_met"] - mechanism["learning_more_time_in_A"] == 3
        and mechanism["learning_longer_in_A_visits"]
    )
    # the default is the exploring configuration, its departures named in the summary
    assert saved["configuration"] == "exploring" and {"eps_coupling", "g", "damping"} <= set(saved["departures"])
    assert saved["exploration"]["steps"] == round(6 * PERIOD / 0.05)
    pngs = sorted(p.name for p in (tmp_path / "ex").glob("*.png"))
    assert len(pngs) >= 4 and all(_is_png(tmp_path / "ex" / p) for p in pngs)
    assert summary["claims"].keys() == saved["claims"].keys()
    assert saved["seed"] == 0  # the seed of the initial phases, so the run can be made again
    loaded = ExplorationStudy.load(tmp_path / "ex" / "summary.json")
    assert loaded.to_json() == saved and loaded.claims["d"] == saved["claims"]["d"]
    assert loaded.figure8["grid"] == 2 and loaded.visits is None  # the figures' data is not saved
    # the scalar series went to the CSV logger too, unthinned at this size
    steps, values = read_csv_series(tmp_path / "ex" / "logs" / "exploration", "E/basic_0")
    assert steps == sorted(steps) and max(values) == pytest.approx(saved["systems"][0]["max_E"], rel=1e-12)
    # E_d through the same run: the waves scored on the run's map and on another one given
    (report,) = recipe("massspring_aspiration").main([str(tmp_path / "ex"), "--map", "0.2:[[0,0],[1,1],[2,2],[3,3]]"])
    own, other = report["maps"]
    assert own["variance"] == 0.5 and len(own["wave_scores"]) == 2 and 0 < max(own["wave_scores"]) < 0.05
    assert other["centers"][0] == [0.0, 0.0] and other["ed_needed"] == pytest.approx(
        max(other["wave_scores"]) / 0.413, rel=1e-3
    )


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
