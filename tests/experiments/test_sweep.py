"""The sweep over the paper's ambiguous choices (neurobody.experiments.sweep and its recipe,
recipes/massspring_sweep.py): configurations are batched by circuit, identical runs are shared, a
batched configuration gives what it gives alone, and a tiny sweep writes its folders, summary and
table."""

from __future__ import annotations

import importlib
import json

import pytest
import torch

from neurobody.experiments.runs import Stepping
from neurobody.experiments.sweep import (
    CONFIGURATIONS,
    SweepJob,
    SweepResult,
    SweepSettings,
    batch_config,
    batches,
    landscapes_and_wander,
    with_mu_held,
)
from tests.helpers import RECIPES

#: a tiny setting: eager, a coarse step, a 2 x 2 grid, a few revolutions
TINY = ["--grid", "2", "--revolutions", "4", "--wander-runs", "2", "--wander-after", "1", "--late", "2"]
TINY += ["--dt", "0.05", "--stepping", "eager", "--no-progress", "--workers", "local"]


@pytest.fixture
def sweep(monkeypatch):
    monkeypatch.syspath_prepend(str(RECIPES))
    return importlib.import_module("massspring_sweep")


def test_batches_group_by_circuit_and_share_identical_runs():
    names = ("default", "prestretch_3", "ed_printed", "timing_phase")
    configs = {n: CONFIGURATIONS[n][1] for n in names}
    assert batches(configs) == [[["default"], ["prestretch_3"]], [["ed_printed"]], [["timing_phase"]]]
    # with mu held, eq (10)'s reading does not enter: ed_printed shares the default's runs
    held = {n: with_mu_held(c) for n, c in configs.items()}
    assert batches(held) == [[["default", "ed_printed"], ["prestretch_3"]], [["timing_phase"]]]
    one = batch_config([configs["default"], configs["prestretch_3"]], 2, learning=0.0)
    assert one.prestretch.tolist() == [2.0, 2.0, 3.0, 3.0] and one.ib_sign.tolist() == [-1.0] * 4
    assert one.learning == 0.0


def test_unknown_configuration_is_refused(sweep):
    with pytest.raises(SystemExit):
        sweep.parse_args(["--configs", "default,nonsense"])
    with pytest.raises(ValueError, match="unknown configuration.*nonsense"):
        SweepSettings(names=("default", "nonsense"))


@pytest.mark.slow
def test_tiny_sweep_writes_its_summary_and_table(sweep, tmp_path):
    out = tmp_path / "sweep"
    names = ["default", "prestretch_3", "ed_printed"]
    explore = ["--explore", "--explore-periods", "4", "--explore-seeds", "1"]
    summary = sweep.main(["--out", str(out), "--configs", ",".join(names)] + explore + TINY)
    results = summary["configurations"]
    assert list(results) == names
    for name in names:
        r = results[name]
        assert {"description", "config", "landscape", "wander", "explore", "landscape_runs_shared_by"} <= set(r)
        assert r["landscape"]["systems"] == 5 and len(r["landscape"]["final_points"]) == 5  # 2 x 2 and (0, 0)
        assert r["landscape"]["in_phase_stable"] in (True, False)
        assert {"clusters", "in_phase_runs", "in_phase_stable", "final_mass_radius_mean"} <= set(r["landscape"])
        assert r["wander"]["runs"] == 2 and r["wander"]["z"] == pytest.approx(0.41)
        assert 0 < r["wander"]["cells_visited_fraction"] <= 1
        assert {"mechanism", "d", "e"} == set(r["explore"]["claims"])
        for f in ("summary.json", "landscape.png", "wander.png"):
            assert (out / name / f).stat().st_size > 0, (name, f)
    assert results["ed_printed"]["landscape_runs_shared_by"] == ["default", "ed_printed"]
    assert results["ed_printed"]["landscape"] == results["default"]["landscape"]
    assert results["prestretch_3"]["landscape"]["final_points"] != results["default"]["landscape"]["final_points"]
    # the explorations do differ in eq (10): ed_printed is a batch of its own there
    assert results["ed_printed"]["explore"]["explore_batch"] != results["default"]["explore"]["explore_batch"]
    saved = json.loads((out / "sweep_summary.json").read_text())
    assert list(saved["configurations"]) == names
    assert SweepResult.load(out / "sweep_summary.json").to_json() == saved
    assert [b["stage"] for b in saved["batches"]] == ["landscape", "explore", "explore"]
    rows = [line for line in (out / "sweep_table.md").read_text().splitlines() if line.startswith("| ")]
    assert len(rows) == 1 + len(names) and rows[1].startswith("| default |")
    with pytest.raises(SystemExit, match="not empty"):
        sweep.main(["--out", str(out)])
    # an interrupted sweep resumes: its complete runs are loaded, an incomplete one is run again
    meta = out / "runs" / "explore_1" / "run" / "meta.json"
    meta.write_text(meta.read_text().replace('"complete": true', '"complete": false'))
    again = sweep.main(["--out", str(out), "--configs", ",".join(names), "--resume"] + explore + TINY)
    reused = [b.get("reused") for b in again["batches"] if b["stage"] == "explore"]
    assert reused[0] == str(out / "runs" / "explore_0" / "run") and reused[1] is None
    for name in names:
        assert again["configurations"][name]["explore"]["claims"] == results[name]["explore"]["claims"], name

    # prestretch_3 alone gives what it gave in the batch
    alone = SweepSettings(
        names=("prestretch_3",), grid=2, revolutions=4, wander_runs=2, wander_after=1, late=2, dt=0.05
    )
    solo, _, _ = landscapes_and_wander(
        SweepJob(
            alone,
            {"prestretch_3": CONFIGURATIONS["prestretch_3"][1].with_(dt=0.05)},
            tmp_path / "alone",
            Stepping(mode="eager", progress=False),
        )
    )
    torch.testing.assert_close(
        torch.tensor(solo["prestretch_3"]["landscape"]["final_points"]),
        torch.tensor(results["prestretch_3"]["landscape"]["final_points"]),
        rtol=0,
        atol=1e-12,
    )


def test_sweep_with_the_lock_analysis_adds_its_columns(sweep, tmp_path):
    """--lock adds each configuration's lock analysis and three columns; a landscape with no two
    converged waves (a few revolutions here) gives none, shown as '-'."""
    out = tmp_path / "sweep"
    lock = ["--lock", "--lock-runs", "1", "--lock-revolutions", "4"]
    summary = sweep.main(["--out", str(out), "--configs", "default"] + lock + TINY)
    assert summary["configurations"]["default"]["lock"] == []
    table = (out / "sweep_table.md").read_text()
    assert "E_d needed to leave" in table
    row = [line for line in table.splitlines() if line.startswith("| default |")][0]
    assert row.rstrip(" |").endswith("- | - | -")
