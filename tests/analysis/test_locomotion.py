"""Locomotion analysis of the robots' explorations (sections 4.5-4.6, Figures 11-16): limb phase
differences, visits with limb phases, path length and straightness."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from neurobody.analysis.locomotion import limb_columns, limb_phases, limb_visits, path_metrics


def test_limb_columns_pick_each_limbs_first_cpg():
    assert limb_columns([0, 2, 4]) == [1, 3]  # the swimmer's arms: CPGs 3 and 5 against CPG 1
    assert limb_columns([0, 2, 4, 6]) == [1, 3, 5]
    for bad in ([0], [2, 4], [0, 2, 2]):
        with pytest.raises(ValueError, match="distinct limbs"):
            limb_columns(bad)
    phi = torch.tensor([[0.1, 0.2, 0.3, 4.0, 0.5]], dtype=torch.float64)
    torch.testing.assert_close(limb_phases(phi, [0, 2, 4]), torch.tensor([[0.2, 4.0 - 2 * math.pi]]).double())


def test_limb_visits_keep_every_limb_phase():
    t = torch.arange(10, dtype=torch.float64) * 0.5
    mu = torch.tensor([0.5, 0.0, 0.0, 0.0, 0.5, 0.5, 0.0, 0.0, 0.0, 0.0], dtype=torch.float64)
    e = torch.tensor([0.1, 0.2, 0.6, 0.4, 0.1, 0.1, 0.3, 0.9, 0.8, 0.7], dtype=torch.float64)
    phi = torch.stack([t, -t, 2 * t], dim=1)
    first, second = limb_visits(t, mu.unsqueeze(-1), e, phi, system=3)
    assert (first.start, first.duration, first.max_e, first.time_at_max) == (0.5, 1.5, 0.6, 1.0)
    assert first.phi_at_max == pytest.approx((1.0, -1.0, 2.0)) and not first.open
    assert first.mean_e == pytest.approx(0.4) and first.system == 3
    assert (second.start, second.duration, second.time_at_max, second.open) == (3.0, 2.0, 3.5, True)
    assert (second.start_index, second.stop_index) == (6, 10)
    with pytest.raises(ValueError, match=r"phi \[T, d\]"):
        limb_visits(t, mu, e, phi[:5])


def test_path_metrics_ignore_the_sway_within_a_stroke():
    t = np.linspace(0.0, 10.0, 1001)
    straight = np.stack([0.1 * t + 0.02 * np.sin(2 * np.pi * t), 0.03 * np.sin(2 * np.pi * t)], axis=1)
    m = path_metrics(t, straight, period=1.0)
    assert m.net_displacement == pytest.approx(1.0, abs=1e-9)
    assert m.straightness == pytest.approx(1.0, abs=1e-9) and m.speed == pytest.approx(0.1, abs=1e-9)
    circle = np.stack([np.cos(2 * np.pi * t / 10), np.sin(2 * np.pi * t / 10)], axis=1)
    c = path_metrics(t, circle, period=1.0)
    assert c.path_length == pytest.approx(2 * np.pi, rel=0.02) and c.straightness < 1e-6
    assert math.isnan(path_metrics(t, np.zeros((len(t), 2)), 1.0).straightness)
