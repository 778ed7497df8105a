"""The paper's basic-system figures as calibration terms (neurobody.analysis.paper_fit)."""

import math

import pytest
import torch

from neurobody.analysis.paper_fit import DEFAULT_WEIGHTS, PAPER_ATTRACTORS, paper_objective, paper_terms
from neurobody.architectures import PaperConfig
from neurobody.experiments.massspring import massspring_circuit
from neurobody.recording import EventLog


def events(per_run: list[list[tuple[float, float]]], period: float = 8.0) -> EventLog:
    batch, time, values = [], [], []
    for b, points in enumerate(per_run):
        for k, p in enumerate(points):
            batch.append(b)
            time.append((k + 1) * period)
            values.append(p)
    return EventLog(
        torch.tensor(batch), torch.tensor(time, dtype=torch.float64), torch.tensor(values, dtype=torch.float64)
    )


def test_terms_of_the_paper_figures_are_zero():
    a, b = PAPER_ATTRACTORS
    grid = events([[a] * 60, [b] * 60, [a] * 60])
    initial = torch.zeros(3, 2, dtype=torch.float64)
    # the in-phase run leaves (0, 0); at mu 0.9 the phases hold, at 0.96 they move a little, at 1 a lot
    in_phase = events([[(0.0, 0.0)] * 30 + [a] * 30])
    steady = [(1.0, -2.8)] * 60
    weak = [(1.0 + 0.3 * (k % 2), -2.8) for k in range(60)]
    # at mu = 1 the orbit jumps about the whole torus (a low-discrepancy sequence)
    chaos = [(2 * math.pi * ((0.618 * k) % 1) - math.pi, 2 * math.pi * ((0.414 * k) % 1) - math.pi) for k in range(60)]
    fig3 = events([steady, weak, chaos])
    mu = torch.tensor([0.9, 0.96, 1.0], dtype=torch.float64)
    terms = paper_terms(grid, initial, in_phase, fig3, mu, duration=480.0)
    assert set(terms) == set(DEFAULT_WEIGHTS)
    # region A (3rd quadrant) holds none of the grid's points, as few as the least of the others
    assert all(v == pytest.approx(0.0, abs=1e-12) for v in terms.values()), terms


def test_terms_measure_what_is_wrong():
    a = PAPER_ATTRACTORS[0]
    off = (a[0] + 0.3, a[1] - 0.4)
    # one run not converged, in region A's quadrant (half the points), one at a point 0.5 rad from the paper's
    grid = events([[off] * 20, [(-1.0, -1.0 - 0.05 * k) for k in range(20)]])
    in_phase = events([[(0.0, 0.01)] * 20])
    frozen = events([[(0.5, 0.5)] * 20] * 3)
    mu = torch.tensor([0.9, 0.96, 1.0], dtype=torch.float64)
    terms = paper_terms(grid, torch.zeros(2, 2, dtype=torch.float64), in_phase, frozen, mu, duration=160.0)
    # one converged end point: 0.5 rad from attractor 1 and, per axis the short way round the
    # torus, (2 pi - 3.66, 2 pi - 3.56) from attractor 2
    b = PAPER_ATTRACTORS[1]
    d2 = math.hypot(2 * math.pi - abs(off[0] - b[0]), 2 * math.pi - abs(off[1] - b[1]))
    assert terms["attractors"] == pytest.approx((0.5 + d2) / 2)
    assert terms["unconverged"] == pytest.approx(0.5)
    assert terms["in_phase_stable"] == 1.0
    assert terms["stable_at_0.9"] == 0.0
    assert terms["weak_chaos_at_0.96"] == pytest.approx(0.1)
    assert terms["chaos_at_1"] == pytest.approx(0.5)
    # the frozen run visits one cell of 100 at mu = 1
    assert terms["merged_chaos_at_1"] == pytest.approx((0.25 - 0.01) / 0.25)
    assert terms["region_A_not_least"] == pytest.approx(0.5)


def test_objective_evaluates_candidates_in_one_batch():
    """Two candidates (eps_coupling, damping) as one batch of the paper's circuit, eager, tiny."""
    evaluate = paper_objective(
        massspring_circuit, PaperConfig(dt=0.02), ["eps_coupling", "damping"], grid=1, fig3_runs=1, revolutions=1.2
    )
    terms = evaluate(torch.tensor([[0.022, 2.0], [0.088, 1.0]], dtype=torch.float64))
    assert set(terms) == set(DEFAULT_WEIGHTS)
    assert all(v.shape == (2,) and bool(torch.isfinite(v).all()) for v in terms.values())
