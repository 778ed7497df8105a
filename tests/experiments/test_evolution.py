"""The CMA-ES baseline (neurobody.experiments.evolution) on a toy body whose best phase pattern is
known, candidate batching, bad input, and the evolve recipes end to end at a tiny size."""

from __future__ import annotations

import importlib
import json
import math
from dataclasses import replace

import numpy as np
import pytest
import torch

from neurobody.analysis.phase_space import torus_distance
from neurobody.analysis.plotting_evolution import best_so_far_on_grid
from neurobody.analysis.search_comparison import search_summary
from neurobody.body import ExternalBody
from neurobody.experiments.episodes import EpisodeEvaluator, SearchLayout
from neurobody.experiments.evolution import EvolutionSettings, EvolutionStudy, evolve, load_exploration
from neurobody.experiments.robot_registry import Robot, pair_phases
from tests.helpers import RECIPES

TAU = 0.05  # T = 0.41 s: an episode is a few hundred steps


class ToyLimbs(ExternalBody):
    """Three limbs (six muscles) that push the body along x at the speed ``(u_0 + u_2 + u_4)^2``
    of their flexors' activations ``u = tanh(command)``: its mean over a period is largest when
    the three flexors are in phase (the autocovariance of a periodic signal peaks at lag 0), so
    the best limb phase differences are (0, 0). Each muscle's length follows its activation."""

    n_muscles, com_dim = 6, 3

    def __init__(self, batch: int) -> None:
        self.batch_size = batch
        self.reset()

    def reset(self) -> None:
        self.u = torch.zeros(self.batch_size, self.n_muscles, dtype=torch.float64)
        self.v = torch.zeros_like(self.u)
        self.pos = torch.zeros(self.batch_size, 3, dtype=torch.float64)
        self.vel = torch.zeros_like(self.pos)

    def observe(self) -> dict[str, torch.Tensor]:
        return {
            "length": 1.0 + 0.1 * self.u,
            "velocity": self.v,
            "ib": 0.1 * self.u,
            "com_pos": self.pos.clone(),
            "com_vel": self.vel.clone(),
        }

    def advance(self, command: torch.Tensor, duration: float) -> None:
        u = torch.tanh(command.to(torch.float64))
        self.v, self.u = 0.1 * (u - self.u) / duration, u
        self.vel = torch.zeros_like(self.pos)
        self.vel[:, 0] = (u[:, 0] + u[:, 2] + u[:, 4]) ** 2
        self.pos = self.pos + self.vel * duration

    def close(self) -> None:
        pass


TOY = Robot(
    name="toy",
    make_body=ToyLimbs,
    limb_names=("limb 1", "limb 2", "limb 3"),
    limb_muscles=(0, 2, 4),
    gait_phases=pair_phases((0.0, 0.0, 0.0)),
    gait="all limbs in phase",
    sites=(),
    second_joints=(),
    camera="",
    tau=TAU,
    snapshot_figure="",
)


def _toy(batch: int, mode: str = "open_loop", periods: float = 3.0) -> EpisodeEvaluator:
    return EpisodeEvaluator(TOY, batch, mode, TAU, 1.0, periods, stepping="eager")


def test_cma_es_finds_the_toy_bodys_best_phase_pattern():
    settings = EvolutionSettings(seeds=2, budget=58, episode_periods=3, population=6, tau=TAU, stepping="eager")
    search = evolve(TOY, settings, 1.0, progress=False)
    assert search.e.shape == (2, 48) and search.generations == 8
    optimum = _toy(1)(torch.tensor([pair_phases((0.0, 0.0, 0.0))], dtype=torch.float64)).e[0]
    for r in range(2):
        found = torch.tensor(search.best[r]["pair_phases_rad"][1:])  # limbs 2 and 3 against limb 1
        assert float(torus_distance(found, torch.zeros(2))) < 0.5, search.best[r]
        assert search.best[r]["E"] > 0.97 * float(optimum)
        # the random start is worse than what was found
        assert search.e[r, 0] < search.best[r]["E"]
    assert search.verified_e[0] == pytest.approx(float(optimum), rel=0.05)


def test_a_search_killed_after_a_generation_goes_on_from_its_log(tmp_path, monkeypatch):
    """The generations in the log are not evaluated again (their candidates asked anew, told the
    saved E): the search that goes on from a log cut after generation 2 is the uninterrupted one."""
    settings = EvolutionSettings(seeds=1, budget=10, episode_periods=2, population=4, tau=TAU, stepping="eager")
    log = tmp_path / "generations.npz"
    whole = evolve(TOY, settings, 1.0, progress=False, log=log)
    assert whole.generations == 3
    np.savez(log, **{k: v[:2] for k, v in np.load(log).items()})  # as a kill after generation 2 leaves it
    calls, real = [0], EpisodeEvaluator.__call__

    def counted(self, *args):
        calls[0] += 1
        return real(self, *args)

    monkeypatch.setattr(EpisodeEvaluator, "__call__", counted)
    again = evolve(TOY, settings, 1.0, progress=False, log=log)
    assert calls[0] == 2  # generation 3, then the re-measure of each run's best
    for name in ("e", "limbs", "vectors"):
        np.testing.assert_array_equal(getattr(again, name), getattr(whole, name))
    assert again.best == whole.best and again.verified_e == whole.verified_e
    with pytest.raises(ValueError, match="holds generations of another search"):
        evolve(TOY, replace(settings, seed=5), 1.0, progress=False, log=log)


@pytest.mark.parametrize("mode", ["open_loop", "closed_loop"])
def test_candidates_in_one_batch_equal_one_by_one(mode):
    layout = SearchLayout.of(6, mode, (-1.0, 3.0))
    x = np.random.default_rng(1).uniform(-0.4, 0.9, (3, layout.dims))
    phases, weights = layout.phases(x), layout.reflex_weights(x)
    together = _toy(3, mode)(phases, weights)
    single = _toy(1, mode)
    for b in range(3):
        alone = single(phases[b : b + 1], None if weights is None else weights[b : b + 1])
        assert float(alone.e[0]) == pytest.approx(float(together.e[b]), rel=1e-12, abs=1e-12)
        assert torch.allclose(alone.limbs[0], together.limbs[b], atol=1e-12)
    assert len(set(together.e.tolist())) == 3


def test_layout_maps_vectors_to_antiphase_pairs_and_homosynaptic_weights():
    layout = SearchLayout.of(6, "closed_loop", (-1.0, 3.0))
    assert layout.dims == 2 + 6
    x = np.array([[0.25, -0.5] + [0.5] * 6])
    phases = layout.phases(x)[0]
    assert torch.allclose(phases, torch.tensor(pair_phases((0.0, math.pi / 2, -math.pi)), dtype=torch.float64))
    w = layout.reflex_weights(x)[0]
    assert torch.equal(w != 0, torch.arange(12).div(2, rounding_mode="floor") == torch.arange(6)[:, None])
    assert torch.all(w[w != 0] == 1.0)  # the middle of (-1, 3)
    assert SearchLayout.of(6, "open_loop", (-1.0, 3.0)).reflex_weights(x[:, :2]) is None


def test_best_so_far_on_a_grid_holds_each_value_from_its_time_on():
    got = best_so_far_on_grid(np.array([1.0, 2.0]), np.array([[0.3, 0.5]]), np.array([0.5, 1.0, 1.5, 2.0, 9.0]))
    assert np.isnan(got[0, 0]) and got[0, 1:].tolist() == [0.3, 0.3, 0.5, 0.5]


def test_search_summary_counts_a_run_that_never_reached_as_later_than_any():
    t = np.array([10.0, 20.0, 30.0])
    best = [np.array([0.6, 0.9, 0.9]), np.array([0.1, 0.55, 0.6]), np.array([0.1, 0.2, 0.3])]
    gaits = [(0, (0.0, 0.0)), (0, (0.1, 0.0)), (0, (3.0, 3.0)), (1, (0.0, 0.1))]
    d = EvolutionSettings()
    out = search_summary([t] * 3, best, gaits, [(0.0, 0.0), (0.05, 0.0), None], d.thresholds, d.gait_radius)
    assert out["best_E"] == [0.9, 0.6, 0.3] and out["best_E_median"] == 0.6
    nothing = search_summary([t] * 2, [best[0], np.full(3, -np.inf)], [], [None, None], d.thresholds, d.gait_radius)
    assert nothing["best_E"] == [0.9, None] and nothing["best_E_median"] == 0.45
    assert out["time_to_reach"]["0.5"] == {"times_s": [10.0, 20.0, None], "reached": 2, "median_s": 20.0}
    assert out["time_to_reach"]["0.8"] == {"times_s": [20.0, None, None], "reached": 1, "median_s": None}
    assert out["gaits"]["distinct"] == 2 and out["gaits"]["per_run"] == [2, 1, 0]
    assert out["best_gaits"]["distinct"] == 1


def test_bad_input_is_refused_with_its_name():
    with pytest.raises(ValueError, match="mode"):
        EvolutionSettings(mode="closed")
    with pytest.raises(ValueError, match="budget"):
        EvolutionSettings(budget=0)
    with pytest.raises(ValueError, match="weight_range"):
        EvolutionSettings(weight_range=(2.0, 1.0))
    with pytest.raises(ValueError, match="population"):
        EvolutionSettings(population=1)
    with pytest.raises(ValueError, match="stepping"):
        EvolutionSettings(stepping="fast")
    with pytest.raises(ValueError, match="holds no generation"):
        evolve(TOY, EvolutionSettings(budget=1.0, stepping="eager", tau=TAU), 1.0, progress=False)
    evaluator = _toy(2)
    with pytest.raises(ValueError, match="phases must be"):
        evaluator(torch.zeros(3, 6))
    with pytest.raises(ValueError, match="reflex weights are not tuned"):
        evaluator(torch.zeros(2, 6), torch.zeros(2, 6, 12))
    with pytest.raises(FileNotFoundError, match="summary.json is missing"):
        load_exploration(RECIPES)


@pytest.mark.slow
@pytest.mark.parametrize("recipe", ["quadruped_evolve", "swimmer_evolve"])
def test_evolve_recipe_end_to_end(recipe, tmp_path, monkeypatch):
    monkeypatch.syspath_prepend(str(RECIPES))
    module = importlib.import_module(recipe)
    out = tmp_path / recipe
    args = ["--out", str(out), "--seeds", "2", "--budget", "4", "--episode-periods", "0.5", "--population", "4"]
    args += ["--exploration-seeds", "2", "--speed-scale", "10", "--stepping", "eager", "--verify-periods", "0.5"]
    args += ["--window", "1", "--checkpoint", "1"]
    summary = module.main(args)
    assert (out / "evolution.png").stat().st_size > 1000
    assert (out / "exploration" / "summary.json").exists() and (out / "cma_es_episodes.npz").exists()
    saved = json.loads((out / "summary.json").read_text())
    assert EvolutionStudy.load(out / "summary.json").to_json() == saved == summary
    assert saved["exploration_ran_here"] and saved["exploration_simulated_time_s"] == pytest.approx(4.0)
    assert saved["generations"] * saved["population"] * saved["episode_s"] <= 4.0
    assert len(saved["cma_es"]["best_E"]) == 2 and len(saved["exploration_learning"]["best_E"]) == 1
    again = tmp_path / "again"
    loaded = module.main(["--out", str(again), "--exploration", str(out / "exploration")] + args[2:])
    assert not loaded["exploration_ran_here"] and loaded["cma_es"] == saved["cma_es"]
    longer = ["--out", str(tmp_path / "longer"), "--exploration", str(out / "exploration"), "--budget", "5"]
    with pytest.raises(ValueError, match="exceeds the exploration's 4 s"):
        module.main(longer + args[2:4] + args[6:])
