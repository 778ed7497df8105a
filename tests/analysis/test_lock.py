"""Lock analysis (neurobody.analysis.lock): G's inverse, the destabilising mu of a ladder, and the
E_d a system needs to leave a pattern, on cases with known answers."""

import math

import pytest
import torch

from neurobody.analysis.lock import destabilising_mu, g_inverse, lock_table
from neurobody.blocks import BifurcationController


def test_g_inverse_inverts_eq_9():
    g = BifurcationController().sigmoid
    for mu in (0.001, 0.3, 0.5, 0.9, 0.96, 0.999):
        x = g_inverse(mu)
        assert float(g(x)) == pytest.approx(mu, rel=1e-12)
    # G(1/2) = 1/2; the threshold of the stable regime, G(x) = 0.001, at x = 0.93
    assert float(g_inverse(0.5)) == pytest.approx(0.5)
    assert float(g_inverse(0.001)) == pytest.approx(0.5 + math.log(999) / 16)
    with pytest.raises(ValueError, match="0 < mu < 1"):
        g_inverse(1.0)


def test_destabilising_mu_of_a_ladder():
    mus = [0.8, 0.9, 0.96, 0.99, 1.0]
    assert destabilising_mu(mus, [False, False, True, True, True]) == 0.96
    # a run that wanders at 0.9 but holds at 0.96 is not destabilised from 0.9 on
    assert destabilising_mu(mus, [False, True, False, True, True]) == 0.99
    assert math.isnan(destabilising_mu(mus, [False] * 5))
    assert destabilising_mu(mus, [True] * 5) == 0.8
    with pytest.raises(ValueError, match="increase"):
        destabilising_mu([0.9, 0.8], [True, True])


def test_lock_table_known_case():
    mus = [0.9, 0.96, 0.99]
    waves = torch.tensor([[1.0, -2.7], [-2.7, 1.0]], dtype=torch.float64)
    p = torch.tensor([0.2, 0.3], dtype=torch.float64)
    # wave 0 wanders (>0.1 rad per revolution in some run) from 0.96 on, wave 1 only at 0.99;
    # NaN (a run without crossings) counts as not moving
    step = torch.tensor(
        [[[0.01, 0.0], [0.5, 0.02], [0.9, 1.1]], [[0.0, float("nan")], [0.05, 0.02], [0.3, 0.01]]], dtype=torch.float64
    )
    rows = lock_table(waves, p, mus, step)
    assert [r.mu_c for r in rows] == [0.96, 0.99]
    ratio0 = 0.5 + math.log(1 / 0.96 - 1) / 16
    assert rows[0].ratio_c == pytest.approx(ratio0)
    assert rows[0].ed_needed == pytest.approx(0.2 / ratio0)
    assert rows[0].step == pytest.approx((0.01, 0.5, 1.1))
    # a positive Lyapunov exponent at 0.96 also counts as leaving
    lam = torch.zeros(2, 3, 2, dtype=torch.float64)
    lam[1, 1, 0] = 0.05
    rows = lock_table(waves, p, mus, step, lyapunov=lam)
    assert rows[1].mu_c == 0.96
    # a wave that never leaves needs an infinite E_d
    rows = lock_table(waves[:1], p[:1], mus, torch.zeros(1, 3, 2, dtype=torch.float64))
    assert math.isnan(rows[0].mu_c) and rows[0].ed_needed == math.inf
    assert rows[0].to_json()["wave"] == (1.0, -2.7)


def test_lock_analysis_runs_the_ladder_from_given_waves():
    """End to end on the paper's circuit (eager, a coarse step, a few periods): one row per wave
    with its performance on the configuration's map and the measured wander per mu."""
    from neurobody.analysis.lock import lock_analysis
    from neurobody.architectures import PaperConfig
    from neurobody.architectures.paper import EXPLORING_WAVES
    from neurobody.blocks.performance import PAPER_CENTERS, PAPER_HEIGHTS, landscape
    from neurobody.experiments.massspring import massspring_circuit

    config = PaperConfig(dt=0.05)
    rows = lock_analysis(
        massspring_circuit,
        config,
        mus=(0.9, 1.0),
        waves=torch.tensor(EXPLORING_WAVES, dtype=torch.float64),
        runs=1,
        revolutions=3.0,
    )
    assert [r.wave for r in rows] == [tuple(w) for w in EXPLORING_WAVES]
    expected = landscape(
        torch.tensor(EXPLORING_WAVES, dtype=torch.float64),
        torch.tensor(PAPER_CENTERS),
        torch.tensor(PAPER_HEIGHTS),
        0.4,
    )
    assert [r.performance for r in rows] == pytest.approx(expected.tolist())
    assert all(len(r.step) == 2 and r.mu == (0.9, 1.0) for r in rows)
