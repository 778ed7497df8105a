"""A tiny zoo study (neurobody.experiments.zoo): one body, two systems per arm, seconds of
simulated time; every arm measured, the table written, the post-hoc E equal to the simulator's."""

from __future__ import annotations

import math

import numpy as np
import pytest

from neurobody.analysis.zoo_stats import best_window_speed, net_distance, speed_performance, zoo_table
from neurobody.experiments.zoo import LEFT_OUT, ZooSettings, ZooStudy, zoo_study

TINY = ZooSettings(
    bodies=("suite_swimmer6",),
    seeds=2,
    duration=4.0,
    window_periods=0.5,
    checkpoint=2.0,
    window=1.0,
    video=False,
    population=2,
    stepping="eager",
)


@pytest.mark.filterwarnings("ignore:divide by zero:RuntimeWarning")  # CMA-ES with a population of 2
def test_tiny_zoo_study(tmp_path):
    result = zoo_study(TINY, tmp_path)
    (body,) = result.bodies
    assert body["name"] == "suite_swimmer6" and body["pairs"] == 5 and "failed" not in body
    for arm in ("explore", "open_loop", "cma_es"):
        for measure in ("best_E", "best_speed", "distance"):
            s = body["arms"][arm][measure]
            assert len(s["per_system"]) == 2 and s["low"] <= s["mean"] <= s["high"]
            assert all(math.isfinite(v) and v >= 0 for v in s["per_system"])
    # the exploration's E recomputed from its samples is the simulator's (eqs 24-25)
    ex = body["arms"]["explore"]
    assert np.allclose(ex["best_E"]["per_system"], ex["simulated_E_max"]["per_system"], rtol=0.1)
    assert body["arms"]["cma_es"]["episodes_per_run"] == 2
    assert "suite_swimmer6" in result.table and "acrobot" in result.table
    assert (tmp_path / "zoo.md").is_file() and (tmp_path / "best_speed.png").is_file()
    result.save(tmp_path / "summary.json")
    assert ZooStudy.load(tmp_path / "summary.json").table == result.table
    # a second call loads the body instead of running it again
    assert zoo_study(TINY, tmp_path).bodies == result.bodies


def test_measures_of_a_straight_path():
    t = np.linspace(0, 10, 101)
    com = np.zeros((1, len(t), 3))
    com[0, :, 0] = 0.3 * t  # 0.3 m/s along x
    assert net_distance(com)[0] == pytest.approx(3.0)
    assert best_window_speed(t, com, 2.0)[0] == pytest.approx(0.3)
    e = speed_performance(t, com, tau_e=1.0)
    assert e[0, 0] == 0 and e[0, -1] == pytest.approx(0.3 * (1 - math.exp(-10)), rel=1e-9)
    with pytest.raises(ValueError, match="window"):
        best_window_speed(t, com, 20.0)


def test_settings_and_table_refuse_or_report():
    with pytest.raises(ValueError, match="even"):
        ZooSettings(seeds=3)
    with pytest.raises(ValueError, match="duration"):
        ZooSettings(duration=0)
    table = zoo_table([{"name": "x", "pairs": 2, "failed": "diverged"}], LEFT_OUT)
    assert "failed: diverged" in table and "fixed base" in table
