"""The fused step of a noisy circuit (:mod:`neurobody.blocks.noise`): the counter-based generator's
integer hash (int64 products kept in range, masks and shifts) lowered to C++, and the paper's
circuit on the mass-spring with sensor and motor noise, equal eager stepping to 1e-12."""

from __future__ import annotations

import pytest
import torch

from neurobody import Circuit, Simulator
from neurobody.architectures import PaperConfig
from neurobody.blocks.noise import OrnsteinUhlenbeck
from neurobody.experiments.noise import noisy_massspring
from neurobody.fused import compiler
from tests.helpers import assert_runs_close

pytestmark = [
    pytest.mark.skipif(compiler() is None, reason="the fused step needs a C++ compiler"),
    pytest.mark.filterwarnings("error:.*; stepping compiled instead"),
]


def _runs(circuit: Circuit, batch: int, duration: float, dt: float, record: list[str], every: int):
    return [
        Simulator(circuit, dt, record=record, every=every, progress=False, stepping=mode).run(
            circuit.initial_state(batch), duration
        )
        for mode in ("eager", "fused")
    ]


def test_fused_generator_equals_eager_exactly_in_its_integers():
    """The draws themselves: the counter and key advance alike and the increments agree."""
    circuit = Circuit({"ou": OrnsteinUhlenbeck(3, sigma=1.0, theta=2.0, dt=0.01, seed=2**32 - 9)})
    eager, fused = _runs(circuit, 5, 2.0, 0.01, ["ou.z", "ou.eta", "ou.step"], every=10)
    assert torch.equal(fused.records["ou", "step"], eager.records["ou", "step"])
    assert_runs_close(eager, fused, atol=1e-14)


@pytest.mark.parametrize("level", [0.3, 2.0])
def test_fused_noisy_paper_circuit_equals_eager_stepping(level):
    """Basic and learning systems with sensor and motor noise (a level at which the waves hold and
    one at which they do not), every port the exploration records, events included."""
    phases = torch.tensor([[0.0, 2.0, -2.0], [0.0, -2.5, 1.0], [0.0, 0.3, 0.2]], dtype=torch.float64)
    config = PaperConfig(learning=torch.tensor([0.0, 1.0, 1.0]), dt=0.02)
    circuit = noisy_massspring(level, tau=1.0, seed=5)(config, initial_phase=phases)
    record = ["performance.E", "controller.mu", "body.pos", "plasticity.w", "phase.phi", "sensor_noise.eta"]
    eager, fused = _runs(circuit, 3, 9.0, 0.02, record, every=50)
    assert len(eager.events["phase.phase"]) >= 1
    assert float(eager.records["sensor_noise", "eta"].abs().max()) > 0.1 * level
    assert_runs_close(eager, fused)
    assert fused.meta["stepping"] == "fused"
