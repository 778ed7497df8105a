"""Figure 8's procedure (section 4.4) on a short horizon: hold a pattern, learn, regenerate."""

import torch

from neurobody.analysis import landscape_sequences, learn_reflexes
from neurobody.analysis.landscape_learning import initial_state_with_weights
from neurobody.architectures import PaperConfig
from neurobody.blocks.motor import homosynaptic_weights
from neurobody.blocks.performance import PAPER_CENTERS
from neurobody.experiments.massspring import massspring_circuit

# a coarse step keeps the test fast; the CPGs' limit cycle is still resolved
CONFIG = PaperConfig(dt=0.05)
QUICK = {"progress": False, "chunk": 25}


def test_learning_moves_the_weights_and_changes_the_landscape():
    result = landscape_sequences(
        massspring_circuit,
        CONFIG,
        starts=[PAPER_CENTERS[0], None],
        rules=["same", "natural"],
        steps=1,
        grid=2,
        revolutions=4,
        learn_periods=2,
        simulator=QUICK,
    )
    home = homosynaptic_weights(3)
    assert torch.equal(result.base.weights, home)
    assert result.rules == ["same", "natural"]
    for sequence in result.sequences:
        (step,) = sequence
        assert torch.equal(step.weights_before, home)
        assert float((step.weights_after - home).abs().max()) > 1e-4
        assert torch.equal(step.landscape.weights, step.weights_after)
        # the regenerated landscape differs from the basic one (same grid, same deviations)
        torch.testing.assert_close(step.landscape.initial, result.base.initial)
        assert float((step.landscape.final - result.base.final).abs().nan_to_num().max()) > 1e-6
        assert len(step.landscape.points) > 0
    # the manually fixed pattern is held where it was put
    fixed = result.sequences[0][0]
    torch.testing.assert_close(torch.tensor(fixed.held_phi), torch.tensor(PAPER_CENTERS[0]), atol=1e-3, rtol=0)
    shares = result.base.region_share()
    assert abs(sum(shares.values()) - 1.0) < 1e-12


def test_held_learning_with_given_weights_and_a_re_refined_start():
    pattern = torch.tensor([[2.0, -2.0]], dtype=torch.float64)
    w0 = 1.5 * homosynaptic_weights(3)[None]
    w, held = learn_reflexes(massspring_circuit, CONFIG, pattern, w0, periods=1, simulator=QUICK)
    assert w.shape == (1, 3, 6) and not torch.equal(w, w0)
    torch.testing.assert_close(held, pattern, atol=1e-3, rtol=0)
    # the filters start at their inputs under the new weights: no initial transient of the means
    circuit = massspring_circuit(CONFIG.with_(fixed_mu=0.0), initial_phase=torch.zeros(1, 3, dtype=torch.float64))
    state = initial_state_with_weights(circuit, w0)
    assert torch.equal(state["plasticity", "w"], w0)
    yc, yd = circuit.pack(state)
    outputs = circuit.evaluate(circuit.unpack(yc, yd), yc)
    torch.testing.assert_close(state["plasticity", "target_mean"], outputs["alpha"]["alpha"])
    assert not torch.allclose(state["plasticity", "target_mean"], circuit.initial_state(1)["plasticity", "target_mean"])
