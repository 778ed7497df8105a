"""The Darwinian comparison (``neurobody.experiments.darwinian``) at a tiny size: the island
model's migration between runs reaches the archives of a real circuit, each arm's metrics come
from its records, and the study compares every arm with the single lineage (numbers without
meaning at this size)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from neurobody.analysis import random_phases
from neurobody.architectures import PaperConfig
from neurobody.blocks.archive import EMPTY
from neurobody.experiments.darwinian import (
    DarwinianSettings,
    arm_config,
    arm_metrics,
    darwinian_study,
    migration_between,
    run_segments,
)
from neurobody.experiments.massspring import massspring_circuit
from neurobody.simulator import Simulator

TINY = DarwinianSettings(systems=2, periods=3.0, island_size=2, migration_periods=0.5, every=10, dt=0.05)


def test_migration_between_runs_reaches_the_archives():
    config = arm_config(PaperConfig.authors("aspiration", dt=0.05), TINY, "islands")
    circuit = massspring_circuit(config, initial_phase=random_phases(4, 0))
    sim = Simulator(circuit, 0.05, record=["archive.fitness"], every=10, stepping="eager", progress=False)
    state = circuit.initial_state(4)
    # hand-made archives: row r holds one visit of fitness r / 10 + 0.05 (mu starts at 0.5: no visit ends)
    state["archive", "fitness"] = torch.tensor([[r / 10 + 0.05] + [EMPTY] * 4 for r in range(4)], dtype=torch.float64)
    records = run_segments(sim, state, 2.0, 1.0, migration_between(2, 1))
    fitness = records["archive", "fitness"]
    assert fitness[:, 1, 1].tolist() == [EMPTY] * 4  # before the first migration
    # after it each row of an island of two also holds its neighbour's visit
    want = torch.tensor([[0.15, 0.05], [0.15, 0.05], [0.35, 0.25], [0.35, 0.25]], dtype=torch.float64)
    assert torch.allclose(fitness[:, -1, :2], want)


def test_metrics_per_system_pool_an_islands_bodies_in_body_time():
    t = torch.arange(5, dtype=torch.float64) * 10.0
    mu = torch.tensor([[0.5, 0.0, 0.0, 0.5, 0.5], [0.5, 0.5, 0.0, 0.0, 0.0]], dtype=torch.float64)
    e = torch.tensor([[0.1, 0.95, 0.5, 2.0, 0.0], [0.0, 0.0, 0.3, 0.99, 0.2]], dtype=torch.float64)
    phi = torch.tensor([[-1.0, -1.0]], dtype=torch.float64).expand(2, 5, 2)  # region A throughout
    records = TensorDict(
        {
            "time": t.expand(2, 5),
            "controller": {"mu": mu[..., None]},
            "performance": {"E": e[..., None]},
            "phase": {"phi": phi},
        },
        batch_size=[2, 5],
    )
    single = arm_metrics(records, 1, threshold=0.9, budget=50.0)
    assert [m["best_E"] for m in single] == [0.95, 0.99]  # E = 2 came outside the stable regime
    assert [m["reach_s"] for m in single] == [10.0, 30.0]
    assert [m["time_in_A"] for m in single] == [0.4, 0.6]
    (island,) = arm_metrics(records, 2, threshold=0.9, budget=100.0)
    assert island == {"best_E": 0.99, "reach_s": 20.0, "reached": 1.0, "time_in_A": 0.5}
    (never,) = arm_metrics(records, 2, threshold=1.5, budget=100.0)
    assert never["reach_s"] == 100.0 and never["reached"] == 0.0


@pytest.mark.slow
def test_tiny_massspring_study_compares_every_arm_with_the_single_lineage():
    study = darwinian_study(DarwinianSettings(**{**TINY.__dict__, "stepping": "eager"}))
    assert set(study.comparison) == {"archive", "islands", "isolated"}
    assert {len(v) for v in study.systems.values()} == {2}
    for per in study.comparison.values():
        assert set(per) == {"best_E", "reach_s", "reached", "time_in_A"}
        assert all(0 < c["p_value"] <= 1 for c in per.values())
    assert "| islands |" in study.table and np.isfinite(study.budget_s)
    with pytest.raises(ValueError, match="arms"):
        DarwinianSettings(arms=("single", "cma_es"))


@pytest.mark.slow
def test_tiny_quadruped_study_runs_the_island_model_on_mujoco_bodies():
    # eager: the fused co-simulation with an archive takes minutes to compile (docs/beyond_paper_darwinian.md)
    settings = DarwinianSettings(
        robot="quadruped", systems=2, periods=2.0, island_size=2, migration_periods=0.5, every=10,
        arms=("single", "archive", "islands"), speed_scale=2.0, archive_size=2, stepping="eager",
    )  # fmt: skip
    study = darwinian_study(settings)
    assert set(study.comparison) == {"archive", "islands"}
    assert set(study.comparison["islands"]) == {"best_E", "reach_s", "reached", "gaits"}
    assert study.speed_scale == 2.0 and study.threshold == 1.2
