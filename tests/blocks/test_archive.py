"""The archive of the best stable visits (the Darwinian variant, ``neurobody.blocks.archive``) on
hand-made visits: insertion and replacement order, the fitness weights, the pull of eq (11)'s
weights towards the archive, and the island model's migration."""

from __future__ import annotations

import math

import pytest
import torch

from neurobody import Transition
from neurobody.blocks import ReflexPlasticity, VisitArchive, fitness_weights, migrate
from neurobody.blocks.archive import EMPTY, insert_sorted

N = 3


def weights(value: float, batch: int = 1) -> torch.Tensor:
    """A hand-made weight matrix [batch, n, 2n] holding ``value`` everywhere."""
    return torch.full((batch, N, 2 * N), float(value), dtype=torch.float64)


def step(archive: VisitArchive, state: dict, mu: tuple[float, float], e: float, w: float, t: float = 0.0):
    """One discrete update from ``mu[0]`` to ``mu[1]`` with E and the weights given."""
    before = {"mu": torch.tensor([[mu[0]]], dtype=torch.float64), "E": torch.tensor([[e]]), "weights": weights(w)}
    after = {**before, "mu": torch.tensor([[mu[1]]], dtype=torch.float64)}
    new, events = archive.update(Transition(state, state, before, after, torch.tensor([t]), 0.01))
    return {**state, **new}, events["archived"]


def visit(archive: VisitArchive, state: dict, best: float, w: float, t: float = 0.0, stay: int = 3):
    """A whole visit: enter the stable regime, reach E = ``best`` with weights ``w``, leave."""
    state, _ = step(archive, state, (0.5, 0.0), best / 2, w, t)
    for i in range(stay):
        state, _ = step(archive, state, (0.0, 0.0), best if i == 1 else best / 3, w, t + 0.01 * (i + 1))
    return step(archive, state, (0.0, 0.5), best / 4, w, t + 0.01 * (stay + 1))


def test_visits_enter_sorted_best_first_and_the_worst_leaves():
    archive = VisitArchive(N, size=3)
    state = archive.initial_state(1, torch.float64, torch.device("cpu"))
    assert state["fitness"].tolist() == [[EMPTY] * 3]
    slots = []
    for best, w in ((0.5, 1.0), (0.9, 2.0), (0.7, 3.0), (0.2, 4.0), (0.8, 5.0), (0.7, 6.0)):
        state, event = visit(archive, state, best, w)
        assert bool(event.mask[0])
        assert event.values[0, 0] == pytest.approx(best)  # the visit's highest E
        slots.append(int(event.values[0, 1]))
    # 0.2 found a full archive it does not beat (slot 3 = not kept); the second 0.7 comes after the first
    assert slots == [0, 0, 1, 3, 1, 3]
    assert state["fitness"][0].tolist() == pytest.approx([0.9, 0.8, 0.7])
    assert state["members"][0, :, 0, 0].tolist() == [2.0, 5.0, 3.0]  # the weights at each visit's end


def test_a_tie_enters_after_the_entries_it_ties_with():
    fitness = torch.tensor([[0.9, 0.5, EMPTY]], dtype=torch.float64)
    members = torch.tensor([[1.0, 2.0, 0.0]], dtype=torch.float64)
    new_f, new_m = insert_sorted(fitness, members, torch.tensor([[0.5]]), torch.tensor([7.0]), torch.tensor([[True]]))
    assert new_f.tolist() == [[0.9, 0.5, 0.5]] and new_m.tolist() == [[1.0, 2.0, 7.0]]
    same = insert_sorted(fitness, members, torch.tensor([[0.95]]), torch.tensor([7.0]), torch.tensor([[False]]))
    assert torch.equal(same[0], fitness) and torch.equal(same[1], members)


def test_short_visits_and_a_visit_under_way_are_not_archived():
    archive = VisitArchive(N, size=2, min_visit=0.1)
    state = archive.initial_state(1, torch.float64, torch.device("cpu"))
    state, event = visit(archive, state, 0.9, 1.0)  # 0.04 s long
    assert not bool(event.mask[0]) and state["fitness"][0, 0] == EMPTY
    state, _ = step(archive, state, (0.5, 0.0), 0.8, 1.0)
    state, event = step(archive, state, (0.0, 0.0), 0.9, 1.0, 0.5)
    assert not bool(event.mask[0]) and state["visit_best"][0, 0] == pytest.approx(0.9)
    out = archive.state_output(state)
    assert out["filled"].item() == 0.0 and torch.equal(out["target"], torch.zeros(1, N, 2 * N, dtype=torch.float64))


def test_rank_and_softmax_weights():
    fitness = torch.tensor([[0.9, 0.6, 0.3, EMPTY]], dtype=torch.float64)
    rank = fitness_weights(fitness, "rank", 1.0)[0]
    assert rank.tolist() == pytest.approx([1 / x / (1 + 1 / 2 + 1 / 3) for x in (1, 2, 3)] + [0.0])
    assert fitness_weights(fitness, "rank", 0.0)[0].tolist() == pytest.approx([1 / 3] * 3 + [0.0])
    assert fitness_weights(fitness, "rank", 50.0)[0, 0] == pytest.approx(1.0)
    soft = fitness_weights(fitness, "softmax", 10.0)[0]
    raw = [math.exp(10 * (f - 0.9)) for f in (0.9, 0.6, 0.3)]
    assert soft.tolist() == pytest.approx([r / sum(raw) for r in raw] + [0.0])
    assert fitness_weights(torch.full((1, 3), EMPTY), "softmax", 1.0).abs().sum() == 0
    with pytest.raises(ValueError, match="weighting"):
        fitness_weights(fitness, "tournament")


def test_the_target_is_the_fitness_weighted_combination():
    archive = VisitArchive(N, size=3, pressure=1.0)
    state = archive.initial_state(1, torch.float64, torch.device("cpu"))
    for best, w in ((0.9, 3.0), (0.6, 6.0)):
        state, _ = visit(archive, state, best, w)
    out = archive.state_output(state)
    assert out["filled"].item() == 1.0
    # rank weights 1 and 1/2 over two visits: (3 + 6 / 2) / 1.5
    assert torch.allclose(out["target"], weights(4.0))


def test_the_pull_moves_the_weights_only_while_exploring_and_learning():
    plasticity = ReflexPlasticity(N, pull=2.0, gain=torch.tensor([0.0, 1.0, 1.0]))
    state = plasticity.initial_state(3, torch.float64, torch.device("cpu"))
    state["eta"] = torch.tensor([[0.0], [0.0], [1.0]], dtype=torch.float64)  # the third is in a visit
    inputs = {
        "target": torch.zeros(3, N, dtype=torch.float64),
        "afferents": torch.zeros(3, 2 * N, dtype=torch.float64),
        "mu": torch.ones(3, 1, dtype=torch.float64),
        "pull_target": weights(5.0, 3),
        "pull_on": torch.ones(3, 1, dtype=torch.float64),
    }
    state["target_mean"], state["afferent_mean"] = inputs["target"], inputs["afferents"]
    dw = plasticity.derivative(state, inputs)["w"]
    assert dw[0].abs().max() == 0  # a basic system (gain 0) keeps its weights
    assert torch.allclose(dw[1], -2.0 * (state["w"][1] - 5.0))
    assert dw[2].abs().max() == 0  # eta = 1: eq (11) alone (here no error, so no change)
    off = plasticity.derivative(state, {**inputs, "pull_on": torch.zeros(3, 1, dtype=torch.float64)})["w"]
    assert off.abs().max() == 0
    assert "pull_target" not in ReflexPlasticity(N).ports("input")


def test_migration_sends_each_rows_best_to_its_ring_neighbour():
    # two islands of three rows; row r's archive holds (r / 10, EMPTY), members tagged by row
    fitness = torch.tensor([[r / 10 + 0.05, EMPTY] for r in range(6)], dtype=torch.float64)
    members = torch.tensor([[r, -1.0] for r in range(6)], dtype=torch.float64)
    new_f, new_m = migrate(fitness, members, island_size=3)
    # row 0 receives row 2's best, rows 1 and 2 their predecessor's; island 2 likewise (rows 3-5)
    assert new_m[:, 0].tolist() == [2.0, 1.0, 2.0, 5.0, 4.0, 5.0]
    assert new_m[:, 1].tolist() == [0.0, 0.0, 1.0, 3.0, 3.0, 4.0]
    assert new_f[1].tolist() == pytest.approx([0.15, 0.05])
    # a visit that went round the ring is not duplicated
    again = migrate(new_f, new_m, island_size=3)
    assert [len(set(row)) for row in again[0].tolist()] == [2] * 6
    # an empty archive sends nothing; islands of one change nothing
    empty = torch.full((2, 2), EMPTY, dtype=torch.float64)
    assert torch.equal(migrate(empty, torch.zeros(2, 2), 2)[0], empty)
    assert torch.equal(migrate(fitness, members, 1)[1], members)
    with pytest.raises(ValueError, match="islands of 4"):
        migrate(fitness, members, 4)
    with pytest.raises(ValueError, match="migrants"):
        migrate(fitness, members, 3, migrants=3)


def test_bad_settings_are_named():
    with pytest.raises(ValueError, match="size"):
        VisitArchive(N, size=0)
    with pytest.raises(ValueError, match="pressure"):
        VisitArchive(N, size=2, pressure=-1.0)
    with pytest.raises(ValueError, match="pull"):
        ReflexPlasticity(N, pull=0.0)
