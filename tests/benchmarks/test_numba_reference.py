"""Smoke tests of the hand-written numba reference of the paper's closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

pytest.importorskip("numba")

from benchmarks import numba_paper as nb  # noqa: E402


@pytest.fixture(scope="module")
def setup():
    rng = np.random.default_rng(0)
    phases = rng.uniform(-math.pi, math.pi, size=(4, 3))
    return nb.initial_state(phases), nb.make_params(), nb.anchors(3)


def test_layout_is_contiguous():
    for n in (2, 3, 5):
        at = 0
        for start, shape in nb.layout(n).values():
            assert start == at
            at += math.prod(shape)
        assert at == nb.state_size(n) == 2 * n * n + 11 * n + 8


def test_initial_state(setup):
    state, params, anc = setup
    v = nb.unpack(state, 3)
    sig = nb.signals(state, params, anc, nb.PAPER_CENTERS, nb.PAPER_HEIGHTS)
    np.testing.assert_array_equal(v["pos"], 0.0)
    np.testing.assert_allclose(sig["length"], 2.0, rtol=1e-15)
    np.testing.assert_allclose(sig["I"], sig["s"], rtol=1e-15)  # I(0) = s(0): A = B = 0, s_mean = s
    np.testing.assert_array_equal(v["W"][0], np.kron(np.eye(3), np.ones((1, 2))))
    assert float(sig["P"].max()) == 0.0  # no phase measured yet
    # the CPGs sit on the isolated limit cycle at the requested angle-phases
    x, y = nb.limit_cycle_point(np.array([0.0, 1.0, -2.5]))
    theta = np.arctan2(y, x) + np.pi
    np.testing.assert_allclose((theta + np.pi) % (2 * np.pi) - np.pi, [0.0, 1.0, -2.5], atol=1e-6)


def test_body_matches_massspring_block(setup):
    """The reference's mass-spring part agrees with bodies.MassSpring (eqs 13-16)."""
    from bodies import MassSpring

    state, params, anc = setup
    state = state.copy()
    rng = np.random.default_rng(1)
    v = nb.unpack(state, 3)
    v["pos"][:] = 0.4 * rng.standard_normal((4, 2))
    v["vel"][:] = rng.standard_normal((4, 2))
    sig = nb.signals(state, params, anc, nb.PAPER_CENTERS, nb.PAPER_HEIGHTS)
    body = MassSpring(3)
    views = {"pos": torch.from_numpy(v["pos"].copy()), "vel": torch.from_numpy(v["vel"].copy())}
    command = {"command": torch.from_numpy(sig["alpha"].copy())}
    out = body.state_output(views) | body.output(views, command)
    np.testing.assert_allclose(out["length"].numpy(), sig["length"], rtol=1e-14)
    np.testing.assert_allclose(out["velocity"].numpy(), sig["velocity"], rtol=1e-13, atol=1e-15)
    np.testing.assert_allclose(out["ib"].numpy(), sig["ib"], rtol=1e-13, atol=1e-15)
    dy = np.empty(nb.offsets.py_func(3)[-2])
    scratch = nb.work_arrays(3)
    for b in range(4):
        nb.rhs(state[b], dy, 3, params, anc, 0.0, *scratch)
        np.testing.assert_allclose(dy[2:4], body.derivative(views, command)["vel"][b].numpy(), rtol=1e-13, atol=1e-14)


def test_runs_finite_and_batch_equals_one_by_one(setup):
    state, params, anc = setup
    together = state.copy()
    nb.run(together, params, anc, nb.PAPER_CENTERS, nb.PAPER_HEIGHTS, 10_000, 0.01)
    assert np.isfinite(together).all()
    v = nb.unpack(together, 3)
    assert (v["valid"] == 1.0).all()  # CPG 1 went round, the phases were measured
    assert (np.abs(v["phi"]) <= math.pi).all() and (v["E"] > 0).all()
    for b in range(4):
        alone = state[b : b + 1].copy()
        nb.run(alone, params, anc, nb.PAPER_CENTERS, nb.PAPER_HEIGHTS, 10_000, 0.01)
        np.testing.assert_array_equal(alone[0], together[b])


def test_other_muscle_counts():
    for n in (2, 4):
        rng = np.random.default_rng(n)
        state = nb.initial_state(rng.uniform(-math.pi, math.pi, size=(2, n)))
        centers = rng.uniform(-math.pi, math.pi, size=(3, n - 1))
        nb.run(state, nb.make_params(), nb.anchors(n), centers, np.array([1.0, 0.7, 0.5]), 2_000, 0.01)
        assert np.isfinite(state).all()
        assert (nb.unpack(state, n)["valid"] == 1.0).all()


def test_trajectory_records(setup):
    state, params, anc = setup
    s = state[:2].copy()
    traj = nb.trajectory(s, params, anc, nb.PAPER_CENTERS, nb.PAPER_HEIGHTS, 3, 10, 0.01)
    assert traj.shape == (4, 2, nb.state_size(3))
    np.testing.assert_array_equal(traj[0], state[:2])
    np.testing.assert_array_equal(traj[-1], s)
    with pytest.raises(ValueError, match="unknown"):
        nb.make_params(nonsense=1.0)
