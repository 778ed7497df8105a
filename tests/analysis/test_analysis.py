"""Analysis tools: stable-regime visits and their statistics, regions on the torus, the largest
Lyapunov exponent, and the figures of sections 4.3-4.4."""

import math

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from neurobody import Block, Circuit, Port, Simulator, rk4_step
from neurobody.analysis import (
    REGIONS,
    Landscape,
    Visit,
    find_visits,
    largest_lyapunov,
    lyapunov_of_circuit,
    performance_histograms,
    phase_wander,
    random_phases,
    region_index,
    region_of,
    region_statistics,
    residence,
    stable_points,
    stable_stretches,
    torus_distance,
    visits_of_run,
    wrap,
)
from neurobody.analysis.plotting import (
    plot_epoch_time_course,
    plot_performance_histograms,
    plot_region_bars,
    plot_visits_map,
)
from neurobody.block import register_parameters
from neurobody.blocks import wrap_angle
from neurobody.blocks.motor import homosynaptic_weights
from neurobody.blocks.performance import PAPER_CENTERS
from neurobody.recording import EventLog, Run
from tests.helpers import CrossingCounter

DT = 0.5
T0 = 10.0
#: stable stretches [start, stop) of the synthetic trace: open at the start, two inside (one of a
#: single sample), open at the end
STRETCHES = [(0, 5), (20, 30), (50, 51), (90, 100)]


def synthetic_trace(n=100):
    """time, mu [T, 1], E [T, 1], phi [T, 2] with known stable stretches and a known maximum."""
    time = T0 + DT * torch.arange(n, dtype=torch.float64)
    mu = torch.full((n, 1), 0.5, dtype=torch.float64)
    for i0, i1 in STRETCHES:
        mu[i0:i1] = 0.0
    mu[40] = 0.001  # exactly eps: not stable (mu < eps is strict)
    e = torch.linspace(0.0, 0.5, n, dtype=torch.float64)[:, None]
    e[25] = 0.95
    phi = torch.zeros(n, 2, dtype=torch.float64)
    phi[:] = torch.tensor([1.8, 1.8], dtype=torch.float64)  # region D by default
    phi[20:30] = torch.tensor([-1.4, -1.3], dtype=torch.float64)  # the visit at [20, 30) is in A
    phi[28:30] = torch.tensor([1.5, -1.9], dtype=torch.float64)  # ... with two samples in C
    phi[25] = torch.tensor([-1.5, -1.2], dtype=torch.float64)
    phi[90:] = torch.tensor([-1.9, 1.5 + 2 * math.pi], dtype=torch.float64)  # B, given unwrapped
    return time, mu, e, phi


def make_visit(region, duration, max_e=0.5, system=0, start=0.0):
    return Visit(system, start, start + duration, duration, region, (0.0, 0.0), max_e, max_e, (0.0, 0.0), False, 0, 1)


# -- visits -------------------------------------------------------------------------------------
def test_stable_stretches():
    _, mu, _, _ = synthetic_trace()
    assert stable_stretches(mu) == STRETCHES
    assert stable_stretches(torch.tensor([0.0, float("nan"), 0.0])) == [(0, 1), (2, 3)]
    assert stable_stretches(torch.ones(4)) == []


def test_find_visits_segments_a_synthetic_trace():
    time, mu, e, phi = synthetic_trace()
    visits = find_visits(time, mu, e, phi, system=3)
    assert [(v.start_index, v.stop_index) for v in visits] == STRETCHES
    assert [v.open for v in visits] == [True, False, False, True]
    for v, (i0, i1) in zip(visits, STRETCHES, strict=True):
        assert v.system == 3
        assert v.start == pytest.approx(T0 + DT * i0)
        assert v.duration == pytest.approx(DT * (i1 - i0))
        assert v.end == pytest.approx(v.start + v.duration)
        assert v.mean_e == pytest.approx(float(e[i0:i1].mean()))
    a = visits[1]
    assert a.region == "A"  # 8 of its 10 samples are in A
    assert a.max_e == pytest.approx(0.95)
    assert a.phi_at_max == pytest.approx((-1.5, -1.2))
    assert [v.region for v in visits] == ["D", "A", "D", "B"]
    assert visits[3].phi == pytest.approx((-1.9, 1.5))  # wrapped before averaging
    # the single-sample visit (0.5 s) goes with min_duration = 1 s; the open ones stay
    kept = find_visits(time, mu[:, 0], e[:, 0], phi, min_duration=1.0)
    assert [(v.start_index, v.stop_index) for v in kept] == [(0, 5), (20, 30), (90, 100)]
    assert find_visits(time, mu, e, phi, eps=0.0) == []


def test_find_visits_rejects_irregular_or_mismatched_records():
    time, mu, e, phi = synthetic_trace()
    bad = time.clone()
    bad[50:] += 0.1
    with pytest.raises(ValueError, match="regularly sampled"):
        find_visits(bad, mu, e, phi)
    with pytest.raises(ValueError, match="expected time"):
        find_visits(time, mu[:-1], e, phi)


def test_visits_of_run_over_a_batch():
    time, mu, e, phi = synthetic_trace()
    records = TensorDict(
        {
            "controller": {"mu": torch.stack([mu, torch.ones_like(mu)])},
            "performance": {"E": torch.stack([e, e])},
            "phase": {"phi": torch.stack([phi, phi])},
            "time": torch.stack([time, time]),
        },
        batch_size=[2, len(time)],
    )
    run = Run(records, {}, TensorDict({}, batch_size=[2]), float(time[-1]), len(time))
    visits = visits_of_run(run)
    assert len(visits) == len(STRETCHES) and {v.system for v in visits} == {0}
    del records["performance"]
    with pytest.raises(KeyError, match="performance.E"):
        visits_of_run(run)


# -- regions ------------------------------------------------------------------------------------
def test_region_wrap_reuses_the_blocks_definition():
    x = torch.linspace(-20, 20, 101, dtype=torch.float64)
    assert torch.equal(wrap(x), wrap_angle(x))
    a, b = torch.tensor([[3.1, -3.1]], dtype=torch.float64), torch.tensor([[-3.1, 3.1]], dtype=torch.float64)
    assert float(torus_distance(a, b)) == pytest.approx(math.hypot(2 * math.pi - 6.2, 2 * math.pi - 6.2))


def test_quadrants_hold_the_paper_centers():
    centers = torch.tensor(PAPER_CENTERS, dtype=torch.float64)
    for scheme in ("quadrant", "nearest"):
        assert list(region_of(centers, scheme)) == list(REGIONS)
        # a whole turn away is the same point on the torus
        assert list(region_of(centers + 2 * math.pi * torch.tensor([1.0, -2.0]), scheme)) == list(REGIONS)


def test_region_assignment_across_the_wrap():
    pts = torch.tensor(
        [
            [3.1, -3.1],  # 4th quadrant, but nearest to D across both edges
            [-3.1, 3.1],  # 2nd quadrant, nearest to D too
            [math.pi + 0.3, -0.5],  # beyond pi: wraps to (-pi + 0.3, -0.5), the 3rd quadrant
            [2 * math.pi - 1.4, 2 * math.pi - 1.3],  # A, one turn away on both axes
            [-math.pi, -math.pi],  # -pi is negative: A
            [math.pi, 0.0],  # pi wraps to -pi: B (a zero phase counts as positive)
        ],
        dtype=torch.float64,
    )
    assert list(region_of(pts, "quadrant")) == ["C", "B", "A", "A", "A", "B"]
    assert list(region_of(pts[:4], "nearest")) == ["D", "D", "A", "A"]
    assert str(region_of(pts[0])) == "C"  # a single pair gives a 0-d array
    assert region_of(pts.reshape(2, 3, 2)).shape == (2, 3)
    with pytest.raises(ValueError, match="unknown region scheme"):
        region_of(pts, "voronoi")


def test_nearest_region_matches_brute_force_on_the_torus():
    g = torch.Generator().manual_seed(0)
    pts = 20 * torch.rand(500, 2, generator=g, dtype=torch.float64) - 10  # far outside [-pi, pi)
    centers = torch.tensor(PAPER_CENTERS, dtype=torch.float64)
    shifts = 2 * math.pi * torch.tensor([[i, j] for i in range(-3, 4) for j in range(-3, 4)], dtype=torch.float64)
    images = centers[:, None, :] + shifts[None]  # [4, 49, 2]: every copy of each center
    d = torch.linalg.vector_norm(pts[:, None, None, :] - images[None], dim=-1).amin(dim=-1)  # [500, 4]
    assert torch.equal(region_index(pts, "nearest"), d.argmin(dim=-1))


# -- statistics ---------------------------------------------------------------------------------
def test_region_statistics_of_synthetic_visits():
    visits = [make_visit("A", 2.0), make_visit("A", 4.0), make_visit("B", 10.0), make_visit("D", 1.0)]
    stats = region_statistics(visits, total_time=100.0)
    assert list(stats) == list(REGIONS)
    assert stats["A"].count == 2 and stats["A"].total_duration == 6.0 and stats["A"].mean_duration == 3.0
    assert stats["A"].residence_fraction == pytest.approx(0.06)
    assert stats["B"].count == 1 and stats["B"].residence_fraction == pytest.approx(0.1)
    assert stats["C"].count == 0 and stats["C"].total_duration == 0.0 and math.isnan(stats["C"].mean_duration)
    assert sum(s.count for s in stats.values()) == len(visits)
    with pytest.raises(ValueError):
        region_statistics(visits, total_time=0.0)


def test_residence_fractions():
    time, mu, _, phi = synthetic_trace()
    res = residence(phi, mu, time)
    regions = region_of(phi)
    stable = mu[:, 0] < 1e-3
    for r in REGIONS:
        assert res[r].time == pytest.approx(DT * np.sum(regions == r))
        assert res[r].fraction == pytest.approx(np.mean(regions == r))
        assert res[r].stable_time == pytest.approx(DT * np.sum((regions == r) & stable.numpy()))
    assert sum(x.fraction for x in res.values()) == pytest.approx(1.0)
    assert sum(x.stable_fraction for x in res.values()) == pytest.approx(1.0)
    assert sum(x.stable_time for x in res.values()) == pytest.approx(DT * int(stable.sum()))
    # a batch [B, T] with its times [B, T]
    batched = residence(torch.stack([phi, phi]), torch.stack([mu, mu]), torch.stack([time, time]))
    assert batched["A"].time == pytest.approx(2 * res["A"].time)
    assert batched["A"].fraction == pytest.approx(res["A"].fraction)
    assert math.isnan(residence(phi, torch.ones_like(mu), time)["A"].stable_fraction)


def test_stable_points():
    time, mu, e, phi = synthetic_trace()
    p, ev = stable_points(phi, mu, e)
    n = sum(i1 - i0 for i0, i1 in STRETCHES)
    assert p.shape == (n, 2) and ev.shape == (n,)
    assert bool((p >= -math.pi).all() and (p < math.pi).all())


def test_performance_histograms_sum_to_visits_and_duration():
    g = np.random.default_rng(0)
    visits = [
        make_visit("A", float(d), float(e)) for d, e in zip(g.uniform(1, 50, 200), g.uniform(0, 1, 200), strict=True)
    ]
    visits += [make_visit("B", 3.0, 1.0), make_visit("B", 5.0, 1.2), make_visit("C", 7.0, -0.1)]
    h = performance_histograms(visits)
    assert h.edges.shape == (11,) and h.counts.shape == h.durations.shape == (10,)
    assert h.counts.sum() == len(visits)
    assert h.durations.sum() == pytest.approx(sum(v.duration for v in visits))
    assert h.counts[-1] >= 2 and h.counts[0] >= 1  # E = 1 and above in the last bin, below 0 in the first
    coarse = performance_histograms(visits[:3], bins=[0.0, 0.5, 1.0])
    assert coarse.counts.tolist() == [sum(v.max_e < 0.5 for v in visits[:3]), sum(v.max_e >= 0.5 for v in visits[:3])]
    assert performance_histograms([]).counts.sum() == 0
    with pytest.raises(ValueError):
        performance_histograms(visits, bins=[1.0, 0.0])


# -- Lyapunov exponents -------------------------------------------------------------------------
def lorenz(t, y, sigma=10.0, rho=28.0, beta=8.0 / 3.0):
    x, v, z = y.unbind(-1)
    return torch.stack([sigma * (v - x), x * (rho - z) - v, x * v - beta * z], dim=-1)


def test_phase_wander_tells_a_locked_run_from_a_moving_one():
    k = torch.arange(20, dtype=torch.float64)
    locked = torch.ones(20, 2, dtype=torch.float64)
    moving = torch.stack([wrap(0.5 * k), torch.zeros(20, dtype=torch.float64)], dim=-1)  # 0.5 rad a revolution
    batch = torch.cat([torch.zeros(20), torch.ones(20)]).long()
    step, cells = phase_wander(batch, torch.cat([k, k]), torch.cat([locked, moving]), 3, after=5.0, bins=10)
    assert float(step[0]) == 0.0 and float(cells[0]) == pytest.approx(0.01)
    assert float(step[1]) == pytest.approx(0.5)  # across the wrap too
    assert float(cells[1]) == pytest.approx(0.1)  # 15 points along phi_12 fill its row of 10 cells
    assert math.isnan(float(step[2])) and float(cells[2]) == 0.0  # no points


def test_random_phases_are_seeded_and_start_cpg1_at_zero():
    a, b = random_phases(5, seed=3), random_phases(5, seed=3)
    assert torch.equal(a, b) and not torch.equal(a, random_phases(5, seed=4))
    assert a.shape == (5, 3) and bool((a[:, 0] == 0).all())
    assert bool(((a >= -math.pi) & (a < math.pi)).all())


def test_landscape_from_events():
    # run 0 settles at the in-phase point, run 1 wanders off; run 2 has no points
    points = [[0.3, 0.0], [0.05, 0.0], [0.01, 0.0], [1.0, 1.0], [2.0, 2.0], [2.5, 2.0]]
    ev = EventLog(
        torch.tensor([0, 0, 0, 1, 1, 1]),
        torch.arange(6, dtype=torch.float64),
        torch.tensor(points, dtype=torch.float64),
    )
    initial = torch.tensor([[0.1, 0.0], [1.0, 1.0], [0.0, 0.0]], dtype=torch.float64)
    land = Landscape.from_events(ev, initial, homosynaptic_weights(3), 10.0, k=2)
    torch.testing.assert_close(land.final[:2], torch.tensor([[0.01, 0.0], [2.5, 2.0]], dtype=torch.float64))
    assert land.ended_near().tolist() == [True, False, False]
    assert land.converged().tolist() == [True, False, False]
    drift = land.drift()
    assert float(drift[0]) == pytest.approx(0.09) and math.isnan(float(drift[2]))


def test_lorenz_has_a_positive_exponent():
    g = torch.Generator().manual_seed(1)
    y0 = torch.tensor([1.0, 1.0, 20.0], dtype=torch.float64) + torch.randn(4, 3, generator=g, dtype=torch.float64)
    dt = 0.01
    lam = largest_lyapunov(lambda y: rk4_step(lorenz, 0.0, y, dt), y0, dt, 5000, 10, transient_steps=500)
    assert lam.shape == (4,)
    assert bool(((lam > 0.7) & (lam < 1.1)).all()), lam  # the literature: 0.906


def test_damped_oscillator_has_a_negative_exponent():
    omega, zeta, dt = 2.0, 0.1, 0.01
    f = lambda t, y: torch.stack([y[:, 1], -(omega**2) * y[:, 0] - 2 * zeta * omega * y[:, 1]], dim=-1)  # noqa: E731
    y0 = torch.tensor([[1.0, 0.0], [0.0, 3.0]], dtype=torch.float64)
    lam = largest_lyapunov(lambda y: rk4_step(f, 0.0, y, dt), y0, dt, 3000, 20)
    np.testing.assert_allclose(lam, -zeta * omega, rtol=0.05)
    with pytest.raises(ValueError):
        largest_lyapunov(lambda y: y, y0, dt, 10, 20)


class Damped(Block):
    """x'' + 2 zeta omega x' + omega^2 x = 0 from (1, 0): Lyapunov exponent -zeta omega."""

    def __init__(self, omega, zeta):
        super().__init__()
        register_parameters(self, None, omega=omega, zeta=zeta)
        self.state_ports = (Port("x", (1,)), Port("v", (1,)))
        self.output_ports = (Port("x", (1,), feedthrough=False),)

    def state_output(self, state):
        return {"x": state["x"]}

    def derivative(self, state, inputs):
        x, v = state["x"], state["v"]
        return {"x": v, "v": -(self.omega**2) * x - 2 * self.zeta * self.omega * v}

    def initial_state(self, batch, dtype, device):
        return {"x": torch.ones(batch, 1, dtype=dtype, device=device), "v": torch.zeros(batch, 1, dtype=dtype)}


@pytest.mark.parametrize("omega", [2.0, torch.tensor([1.0, 2.0], dtype=torch.float64)])
def test_lyapunov_of_circuit_carries_the_discrete_state(omega):
    zeta = 0.1
    # the crossing counter is discrete state: not perturbed, stepped in both copies
    circuit = Circuit({"osc": Damped(omega, zeta), "count": CrossingCounter()}, wires=["osc.x -> count.u"])
    sim = Simulator(circuit, dt=0.05, progress=False)
    state = circuit.initial_state(2)
    lam = lyapunov_of_circuit(sim, state, duration=60.0, renorm_time=0.5, transient=1.0, t0=5.0)
    np.testing.assert_allclose(lam, -zeta * torch.as_tensor(omega, dtype=torch.float64).expand(2), rtol=0.06)


# -- figures ------------------------------------------------------------------------------------
def is_png(path):
    data = path.read_bytes()
    return len(data) > 1000 and data[:8] == b"\x89PNG\r\n\x1a\n"


def test_plot_epoch_time_course(tmp_path):
    time, mu, e, phi = synthetic_trace()
    path = tmp_path / "fig6.png"
    plot_epoch_time_course(time, mu, e, 0.9 * e, 0.73 - 0.3 * mu, phi, path, title="synthetic")
    assert is_png(path)


def test_plot_visits_map(tmp_path):
    time, mu, e, phi = synthetic_trace()
    visits = find_visits(time, mu, e, phi)
    pts, ev = stable_points(phi, mu, e)
    for name, kwargs in {
        "by_e.png": {"points": pts, "values": ev, "maxima": visits},
        "by_region.png": {"points": pts, "colour_by": "region"},
        "black.png": {"points": pts.numpy(), "colour_by": None},
        "maxima_zoom.png": {"points": visits, "extent": (-math.pi, 0.0, -math.pi, 0.0)},
    }.items():
        plot_visits_map(path=tmp_path / name, **kwargs)
        assert is_png(tmp_path / name)
    with pytest.raises(ValueError, match="values"):
        plot_visits_map(pts, tmp_path / "x.png")


def test_plot_region_bars_and_histograms(tmp_path):
    basic = [make_visit("A", 2.0, 0.9), make_visit("B", 10.0, 0.7), make_visit("C", 8.0, 0.5)]
    learning = [make_visit("A", 6.0, 0.95), make_visit("A", 5.0, 0.92), make_visit("D", 1.0, 0.35)]
    plot_region_bars(region_statistics(basic, 100.0), region_statistics(learning, 100.0), tmp_path / "bars.png")
    assert is_png(tmp_path / "bars.png")
    plot_performance_histograms(performance_histograms(basic), performance_histograms(learning), tmp_path / "h.png")
    assert is_png(tmp_path / "h.png")
