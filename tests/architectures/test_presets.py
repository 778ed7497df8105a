"""The named configurations of the paper's architecture and their departures from the printed model."""

import math

import pytest
import torch

from neurobody.analysis.lock import hills_away_from_waves
from neurobody.architectures.paper import (
    EXPLORING_CENTERS,
    EXPLORING_VARIANCE,
    EXPLORING_WAVES,
    FIRST_EXPLORING_CENTERS,
    PRESETS,
    PaperConfig,
)
from neurobody.blocks.performance import PAPER_CENTERS, PAPER_HEIGHTS, landscape


def test_presets():
    assert PaperConfig.working() == PaperConfig()
    assert set(PRESETS) == {
        "authors_aspiration",
        "authors_aspiration_learning",
        "authors",
        "exploring",
        "first_exploring",
        "working",
        "printed",
    }
    assert PaperConfig.exploring(g=0.3).g == 0.3
    # the printed model departs from nothing; the working one only in the readings that make it move
    assert PaperConfig.printed().departures() == {}
    assert set(PaperConfig.working().departures()) == {"ib_sign", "amplitude", "ed_rule", "dt", "prestretch"}
    first = PaperConfig.first_exploring().departures()
    assert {"eps_coupling", "g", "damping", "centers", "weight_bound"} <= set(first)
    assert first["g"] == {"printed": 0.1, "used": 0.6, "source": "none"}
    # exploring adds three departures to its predecessor's
    exploring = PaperConfig.exploring().departures()
    # sigma^2 0.5 and the drive target dropped by the ablation
    assert set(exploring) == set(first) | {"ed_ratio"}
    assert exploring["ed_ratio"] == {"printed": 5.0, "used": 25.0, "source": "none"}
    assert PaperConfig.exploring(ed_ratio=5.0, centers=FIRST_EXPLORING_CENTERS) == PaperConfig.first_exploring()
    note = PaperConfig.exploring().departure_note()
    assert note.startswith("departures from the printed model:") and "map moved" in note and "g 0.6" in note


@pytest.mark.parametrize(
    "centers, variance, score",
    [(FIRST_EXPLORING_CENTERS, 0.4, 0.03), (EXPLORING_CENTERS, EXPLORING_VARIANCE, 0.01)],
    ids=["first_exploring", "exploring"],
)
def test_exploring_maps_follow_the_design_rule(centers, variance, score):
    """B and C moved away from the exploring model's waves until each scores ``score`` there; A and D stay."""
    moved = hills_away_from_waves(PAPER_CENTERS, PAPER_HEIGHTS, variance, torch.tensor(EXPLORING_WAVES), score=score)
    torch.testing.assert_close(moved, torch.tensor(centers, dtype=torch.float64), atol=0.006, rtol=0)
    assert centers[0] == PAPER_CENTERS[0] and centers[3] == PAPER_CENTERS[3]
    waves = torch.tensor(EXPLORING_WAVES, dtype=torch.float64)
    heights = torch.tensor(PAPER_HEIGHTS, dtype=torch.float64)
    printed = landscape(waves, torch.tensor(PAPER_CENTERS, dtype=torch.float64), heights, variance)
    exploring = landscape(waves, torch.tensor(centers, dtype=torch.float64), heights, variance)
    # on the printed map the waves score about the map's mean over the torus (0.18 at 0.4); moved, little
    assert bool((printed > 0.25).all()) and bool((exploring < score + 0.025).all())


def test_hills_away_from_waves_geometry():
    waves = torch.tensor([[0.0, 0.0]])
    centers = torch.tensor([[0.5, 0.0], [3.0, 3.0]])
    moved = hills_away_from_waves(centers, torch.tensor([1.0, 1.0]), 0.5, waves, score=0.1)
    # the near hill is moved along +x to where it contributes 0.1; the far one stays
    assert math.isclose(float(moved[0, 0]), math.sqrt(2 * 0.5 * math.log(10)), rel_tol=1e-12)
    assert float(moved[0, 1]) == 0.0
    torch.testing.assert_close(moved[1], centers[1].double())
