"""The Darwinian variant's archive (``neurobody.blocks.archive``) on the fused path: the circuit
with the archive and the pull of the reflex weights equals eager stepping, visits archived
included (each system starts stable with a high aspiration, so its first visit ends at once)."""

from __future__ import annotations

import pytest
import torch

from neurobody.architectures import PaperConfig
from neurobody.experiments.massspring import massspring_circuit
from neurobody.fused import compiler
from neurobody.simulator import Simulator
from tests.helpers import assert_runs_close

pytestmark = [
    pytest.mark.skipif(compiler() is None, reason="the fused step needs a C++ compiler"),
    pytest.mark.filterwarnings("error:.*; stepping compiled instead"),
]


def test_fused_archive_circuit_equals_eager_stepping():
    config = PaperConfig.authors(
        "aspiration", archive_size=3, archive_pull=5.0, initial_mu=0.0, initial_ed=2.0, dt=0.02,
        learning=torch.tensor([0.0, 1.0]),
    )  # fmt: skip
    phases = torch.tensor([[0.0, 2.0, -2.0], [0.0, -2.5, 1.0]], dtype=torch.float64)
    circuit = massspring_circuit(config, initial_phase=phases)
    record = ["archive.fitness", "archive.target", "plasticity.w", "controller.mu"]
    eager, fused = (
        Simulator(circuit, 0.02, record=record, every=50, chunk=50, progress=False, stepping=mode).run(
            circuit.initial_state(2), 16.0
        )
        for mode in ("eager", "fused")
    )
    assert fused.meta["stepping"] == "fused"
    assert len(eager.events["archive.archived"]) == 2  # each system's first visit
    assert_runs_close(eager, fused)
