"""The paper's circuit on the mass-spring, end to end: against the independent numba loop, a
seeded golden trajectory, batch against single runs, float32 against float64, the printed model."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from neurobody import Simulator
from neurobody.architectures import PaperConfig
from neurobody.experiments.massspring import massspring_circuit

GOLDEN = Path(__file__).parent / "golden" / "paper_circuit.json"

PHASES = torch.tensor([[0.0, 2.0, -2.0], [0.0, -2.5, 1.0], [0.0, 0.3, 0.2]], dtype=torch.float64)


def paper_run(config: PaperConfig, phases: torch.Tensor, duration: float, dtype=torch.float64, every: int = 100, **kw):
    circuit = massspring_circuit(config, initial_phase=phases)
    sim = Simulator(circuit, dt=config.dt, record=["performance.E", "controller.mu", "body.pos"], every=every, **kw)
    return sim.run(circuit.initial_state(len(phases), dtype=dtype), duration, progress=False)


@pytest.mark.slow
def test_looped_stepping_equals_unrolled_stepping():
    """The paper's circuit stepped in a while_loop (the fast path of long runs) gives the same
    records, state and phase events, bit for bit, as unrolled chunks of the same length."""
    config = PaperConfig(learning=torch.tensor([0.0, 1.0, 1.0]), dt=0.02)
    runs = [paper_run(config, PHASES, 40.0, every=100, chunk=100, stepping=s) for s in ("eager", "loop")]
    assert (runs[0].state == runs[1].state).all()
    for key in runs[0].records.keys(True, True):
        assert torch.equal(runs[0].records[key], runs[1].records[key]), key
    phase = [r.events["phase.phase"] for r in runs]
    assert len(phase[0]) >= 3 * 4  # CPG 1 crosses about every 8.1 s
    for field in ("batch", "time", "values"):
        assert torch.equal(torch.as_tensor(getattr(phase[0], field)), torch.as_tensor(getattr(phase[1], field)))


@pytest.mark.slow
def test_matches_the_independent_numba_loop():
    ref = pytest.importorskip("benchmarks.numba_paper")
    config = PaperConfig()
    circuit = massspring_circuit(config, initial_phase=PHASES)
    state = circuit.initial_state(len(PHASES))
    y = ref.from_framework(state, 3)
    steps = 3000
    ref.run(y, ref.make_params(), ref.anchors(3), ref.PAPER_CENTERS, ref.PAPER_HEIGHTS, steps, config.dt)
    run = Simulator(circuit, dt=config.dt, every=steps).run(state, steps * config.dt, progress=False)
    assert float(run.state["phase", "valid"].min()) == 1.0  # the phase monitor has fired
    views = ref.unpack(y, 3)
    for key, name in ref.FRAMEWORK_NAMES.items():
        np.testing.assert_allclose(
            run.state[key].reshape(views[name].shape).numpy(), views[name], rtol=1e-9, atol=1e-10, err_msg=str(key)
        )


def golden_values(run) -> dict:
    return {
        "E": run.records["performance", "E"][:, :, 0].tolist(),
        "mu": run.records["controller", "mu"][:, :, 0].tolist(),
        "pos": run.records["body", "pos"].tolist(),
    }


@pytest.mark.slow
def test_seeded_golden_trajectory():
    """A short run pinned to a stored trajectory (regenerate: ``python tests/architectures/make_golden.py``)."""
    run = paper_run(PaperConfig(), PHASES, 30.0)
    golden = json.loads(GOLDEN.read_text())
    for key, values in golden_values(run).items():
        np.testing.assert_allclose(values, golden[key], rtol=0, atol=1e-8, err_msg=key)


@pytest.mark.slow
def test_batch_equals_single_runs():
    """Each system of a batch (learning off in the first) runs as it runs alone: its records, its
    final state and its phase events. In the 40 s every system explores (mu rises to 0.7-1), two
    settle again, and CPG 1 crosses its phase reference four times or more."""
    config = PaperConfig(learning=torch.tensor([0.0, 1.0, 1.0]), dt=0.02)
    batch = paper_run(config, PHASES, 40.0)
    mu = batch.records["controller", "mu"][:, :, 0]
    assert (mu.max(dim=1).values > 0.7).all() and (mu[:2, -1] < 0.3).all()
    for i in range(len(PHASES)):
        single = paper_run(config.with_(learning=float(config.learning[i])), PHASES[i : i + 1], 40.0)
        for key in ("performance", "E"), ("controller", "mu"), ("body", "pos"):
            torch.testing.assert_close(batch.records[key][i : i + 1], single.records[key], rtol=0, atol=1e-10)
        for key in single.state.keys(True, True):
            torch.testing.assert_close(batch.state[key][i : i + 1], single.state[key], rtol=0, atol=1e-10, msg=str(key))
        mine, alone = batch.events["phase.phase"].of(i), single.events["phase.phase"]
        assert len(alone.time) >= 4 and len(mine.time) == len(alone.time)
        for field in ("time", "values"):
            torch.testing.assert_close(
                torch.as_tensor(getattr(mine, field)), torch.as_tensor(getattr(alone, field)), rtol=0, atol=1e-10
            )


def test_float32_agrees_with_float64_over_a_short_horizon():
    # the system starts exploring (mu -> 1, maximal chaoticity), so rounding differences grow
    # about fourfold per half second: agreement is only expected over a few seconds
    r64 = paper_run(PaperConfig(), PHASES, 2.0, every=10)
    r32 = paper_run(PaperConfig(), PHASES, 2.0, dtype=torch.float32, every=10)
    assert r32.records["body", "pos"].dtype == torch.float32
    torch.testing.assert_close(r32.records["body", "pos"].double(), r64.records["body", "pos"], rtol=0, atol=1e-5)


@pytest.mark.slow
def test_printed_model_leaves_the_mass_at_rest():
    """Over 10 s, more than a CPG period (8.1 s): every phase of the muscles' drive."""
    config = PaperConfig.printed(dt=0.01)
    run = paper_run(config, PHASES, 10.0)
    assert float(run.records["body", "pos"].abs().max()) < 1e-12
    # ...while the working geometry moves it
    assert float(paper_run(PaperConfig(), PHASES, 10.0).records["body", "pos"].abs().max()) > 0.05


@pytest.mark.slow
def test_holding_the_pattern_disconnects_the_cpgs_sensory_input():
    config = PaperConfig(hold_pattern=True, fixed_mu=0.0)
    circuit = massspring_circuit(config, initial_phase=PHASES)
    assert "cpg.I" in circuit.describe()["disconnected"]
    run = Simulator(circuit, dt=config.dt).run(circuit.initial_state(3), 4 * 8.1128, progress=False)
    phi = run.events["phase.phase"]
    # uncoupled identical oscillators keep their phase differences
    first, last = phi.values[phi.batch == 0][0], phi.values[phi.batch == 0][-1]
    assert torch.allclose(first, last, atol=1e-6)
    torch.testing.assert_close(last, PHASES[0, 1:], atol=1e-3, rtol=0)


@pytest.mark.slow
def test_learning_off_keeps_the_weights():
    """10 s: past the phase monitor's first crossing (8.3 s); the learning system's weights have
    moved by about 1 after 5 s."""
    config = PaperConfig(learning=torch.tensor([0.0, 1.0]), fixed_mu=0.0)
    circuit = massspring_circuit(config, initial_phase=PHASES[:2])
    state = circuit.initial_state(2)
    run = Simulator(circuit, dt=config.dt).run(state, 10.0, progress=False)
    assert torch.equal(run.state["plasticity", "w"][0], state["plasticity", "w"][0])
    assert not torch.equal(run.state["plasticity", "w"][1], state["plasticity", "w"][1])


def test_bad_configuration_errors():
    with pytest.raises(ValueError, match="learning_target"):
        massspring_circuit(PaperConfig(learning_target="beta"))
    with pytest.raises(ValueError, match="phase differences"):
        massspring_circuit(PaperConfig(), n_muscles=4)
    with pytest.raises(ValueError, match="muscles"):
        massspring_circuit(PaperConfig(performance="speed"), n_muscles=1)
    assert massspring_circuit(PaperConfig(performance="speed"), n_muscles=4).blocks["cpg"].state_ports[0].shape == (4,)
    assert math.isclose(PaperConfig.printed().dt, 0.001)
