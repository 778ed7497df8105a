"""E_d through an exploration run (neurobody.analysis.aspiration) on hand-made records."""

import math

import pytest
import torch

from neurobody.analysis.aspiration import chaos_score, unstable_stretches
from neurobody.blocks.constants import EPS_STABLE

F64 = torch.float64


def test_chaos_score_averages_the_map_over_the_high_mu_samples_only():
    centers, heights = torch.tensor([[0.0, 0.0]], dtype=F64), torch.tensor([1.0], dtype=F64)
    phi = torch.tensor([[[0.0, 0.0], [1.0, 0.0], [0.0, 2.0]]], dtype=F64)  # one system, 3 samples
    mu = torch.tensor([[0.95, 0.99, 0.5]], dtype=F64)  # the last one is not chaos
    score, n = chaos_score(phi, mu, centers, heights, variance=0.5, mu_min=0.9)
    assert n == 2 and score == pytest.approx((1.0 + math.exp(-1.0)) / 2)
    assert chaos_score(phi, mu * 0, centers, heights, 0.5) == (pytest.approx(math.nan, nan_ok=True), 0)
    with pytest.raises(ValueError, match="phi must be"):
        chaos_score(phi[..., :1], mu, centers, heights, 0.5)


def test_unstable_stretches_are_the_closed_stretches_with_e_d_at_both_ends():
    stable, high = 0.1 * EPS_STABLE, 0.5
    mu = torch.tensor([high, stable, high, high, high, stable, stable, high, high], dtype=F64)
    time = torch.arange(9, dtype=F64) * 10.0
    e_d = torch.linspace(0.9, 0.1, 9, dtype=F64)
    e = torch.tensor([0.0, 0.0, 0.2, 0.4, 0.6, 0.0, 0.0, 0.0, 0.0], dtype=F64)
    # the first stretch is open at the start and the last at the end: only samples 2-4 count
    (s,) = unstable_stretches(time, mu, e_d, e)
    assert (s.start, s.duration) == (20.0, 30.0)
    assert s.ed_exit == pytest.approx(0.7) and s.ed_entry == pytest.approx(0.4)
    assert s.mean_e == pytest.approx(0.4)
    with pytest.raises(ValueError, match="one value per sample"):
        unstable_stretches(time[:-1], mu, e_d, e)
