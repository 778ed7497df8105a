"""The JAX, diffrax and Brian2 ports of the paper's circuit (benchmarks/bench_peers.py) agree with
the fused step over a few steps, where each peer is installed (the ``peers`` extra)."""

import importlib.util

import numpy as np
import pytest

from benchmarks import bench_peers as bp
from benchmarks import numba_paper as ref

STEPS = 20


def _installed(package: str):
    """Skip unless ``package`` is installed (found without importing it: brian2 needs the shim of
    ``bench_peers.import_brian2`` first)."""
    return pytest.mark.skipif(importlib.util.find_spec(package) is None, reason=f"{package} is not installed")


@pytest.fixture(scope="module")
def fused():
    """The initial state of 3 systems and the fused step's state after ``STEPS`` steps, flat."""
    from neurobody import Simulator
    from neurobody.architectures import PaperConfig
    from neurobody.experiments.massspring import massspring_circuit

    circuit = massspring_circuit(PaperConfig(dt=bp.DT), initial_phase=bp.phases(3))
    state = circuit.initial_state(3)
    run = Simulator(circuit, bp.DT, every=STEPS, chunk=STEPS, stepping="fused", progress=False).run(
        state, STEPS * bp.DT
    )
    return ref.from_framework(state, bp.N), ref.from_framework(run.state, bp.N)


@pytest.mark.parametrize("solver", [pytest.param(s, marks=_installed(s)) for s in ("jax", "diffrax")])
def test_jax_agrees(fused, solver):
    state0, expected = fused
    _, run = bp.jax_runner(solver)
    out = np.asarray(run(state0, STEPS))
    assert bp.gap(out, expected) <= bp.GOAL_AGREEMENT


@_installed("brian2")
def test_brian2_agrees(fused):
    """The Brian2 group (the RK4 stages written out), run by Brian2's numpy target (no C++ build)."""
    state0, expected = fused
    b2 = bp.import_brian2()
    b2.set_device("runtime")
    b2.prefs.codegen.target = "numpy"
    group, monitor = bp.brian2_group(b2, state0, STEPS)
    b2.Network(group, monitor).run(STEPS * bp.DT * b2.second)
    assert bp.gap(bp.brian2_state(group, state0), expected) <= bp.GOAL_AGREEMENT
