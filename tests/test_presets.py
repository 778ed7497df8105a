"""The named configurations of the paper's architecture and their departures from the printed model."""

import math

import torch

from neurobody.analysis.lock import hills_away_from_waves
from neurobody.architectures.paper import EXPLORING_CENTERS, EXPLORING_WAVES, PRESETS, PaperConfig
from neurobody.blocks.performance import PAPER_CENTERS, PAPER_HEIGHTS, landscape


def test_presets():
    assert PaperConfig.working() == PaperConfig()
    assert set(PRESETS) == {"exploring", "working", "printed"}
    assert PaperConfig.exploring(g=0.3).g == 0.3
    # the printed model departs from nothing; the working one only in the readings that make it move
    assert PaperConfig.printed().departures() == {}
    assert set(PaperConfig.working().departures()) == {"ib_sign", "amplitude", "ed_rule", "dt", "prestretch"}
    exploring = PaperConfig.exploring().departures()
    assert {"eps_coupling", "g", "damping", "centers", "weight_bound"} <= set(exploring)
    assert exploring["g"] == {"printed": 0.1, "used": 0.6}
    note = PaperConfig.exploring().departure_note()
    assert note.startswith("departures from the printed model:") and "map moved" in note and "g 0.6" in note


def test_exploring_map_follows_the_design_rule():
    """B and C moved away from the exploring model's waves until each scores 0.03 there; A and D stay."""
    moved = hills_away_from_waves(PAPER_CENTERS, PAPER_HEIGHTS, 0.4, torch.tensor(EXPLORING_WAVES), score=0.03)
    torch.testing.assert_close(moved, torch.tensor(EXPLORING_CENTERS, dtype=torch.float64), atol=0.006, rtol=0)
    assert EXPLORING_CENTERS[0] == PAPER_CENTERS[0] and EXPLORING_CENTERS[3] == PAPER_CENTERS[3]
    waves = torch.tensor(EXPLORING_WAVES, dtype=torch.float64)
    heights = torch.tensor(PAPER_HEIGHTS, dtype=torch.float64)
    printed = landscape(waves, torch.tensor(PAPER_CENTERS, dtype=torch.float64), heights, 0.4)
    exploring = landscape(waves, torch.tensor(EXPLORING_CENTERS, dtype=torch.float64), heights, 0.4)
    # on the printed map the waves score about the map's mean over the torus (0.18); moved, 0.03
    assert bool((printed > 0.25).all()) and bool((exploring < 0.04).all())


def test_hills_away_from_waves_geometry():
    waves = torch.tensor([[0.0, 0.0]])
    centers = torch.tensor([[0.5, 0.0], [3.0, 3.0]])
    moved = hills_away_from_waves(centers, torch.tensor([1.0, 1.0]), 0.5, waves, score=0.1)
    # the near hill is moved along +x to where it contributes 0.1; the far one stays
    assert math.isclose(float(moved[0, 0]), math.sqrt(2 * 0.5 * math.log(10)), rel_tol=1e-12)
    assert float(moved[0, 1]) == 0.0
    torch.testing.assert_close(moved[1], centers[1].double())
