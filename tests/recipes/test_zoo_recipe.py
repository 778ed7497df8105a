"""recipes/zoo_explore.py end to end at a tiny size: one body, two systems per arm, seconds of
simulated time; it writes the table, the figures and a summary, and refuses bad settings."""

from __future__ import annotations

import importlib
import json

import pytest

from tests.helpers import RECIPES

TINY = [
    "--bodies", "suite_swimmer6", "--seeds", "2", "--duration", "4", "--window-periods", "0.5",
    "--checkpoint", "2", "--window", "1", "--no-video", "--population", "2", "--stepping", "eager",
]  # fmt: skip


@pytest.fixture
def zoo_recipe(monkeypatch):
    monkeypatch.syspath_prepend(str(RECIPES))
    return importlib.import_module("zoo_explore")


@pytest.mark.filterwarnings("ignore:divide by zero:RuntimeWarning")  # CMA-ES with a population of 2
def test_zoo_recipe_writes_its_table(zoo_recipe, tmp_path):
    out = tmp_path / "zoo"
    summary = zoo_recipe.main(["--out", str(out), *TINY])
    assert [b["name"] for b in summary["bodies"]] == ["suite_swimmer6"]
    for name in ("zoo.md", "best_speed.png", "distance.png", "suite_swimmer6/body.json"):
        assert (out / name).is_file(), name
    assert json.loads((out / "summary.json").read_text())["table"] == summary["table"]


def test_zoo_recipe_refuses_an_odd_batch(zoo_recipe, tmp_path, capsys):
    with pytest.raises(SystemExit):
        zoo_recipe.main(["--out", str(tmp_path / "z"), "--seeds", "3"])
    assert "even" in capsys.readouterr().err
