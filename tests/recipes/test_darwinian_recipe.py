"""``recipes/massspring_darwinian.py`` end to end at a tiny size (eager, a coarse step, a few
periods): it writes its summary, its table and its figure."""

from __future__ import annotations

import importlib
import json

from tests.helpers import RECIPES


def test_darwinian_recipe_writes_its_summary_table_and_figure(monkeypatch, tmp_path):
    monkeypatch.syspath_prepend(str(RECIPES))
    recipe = importlib.import_module("massspring_darwinian")
    out = tmp_path / "dw"
    argv = ["--out", str(out), "--systems", "2", "--periods", "3", "--every", "10", "--dt", "0.05"]
    recipe.main(argv + ["--arms", "single,archive", "--stepping", "eager"])
    saved = json.loads((out / "summary.json").read_text())
    assert set(saved["comparison"]) == {"archive"} and saved["settings"]["systems"] == 2
    assert "| archive |" in (out / "statistics.md").read_text()
    assert (out / "best_so_far.png").read_bytes()[:4] == b"\x89PNG"
    assert json.loads((out / "arguments.json").read_text())["periods"] == 3.0
