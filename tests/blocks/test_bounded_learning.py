"""Bounded reflex learning (additions to eq 11): the decay towards the homosynaptic weights and
the bound on each weight row's norm, against their equations."""

import pytest
import torch

from neurobody.blocks import ReflexPlasticity
from neurobody.blocks.motor import homosynaptic_weights


def state_and_inputs(batch=2, n=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    r = lambda *s: torch.randn(*s, generator=g, dtype=torch.float64)  # noqa: E731
    state = {
        "w": 3 * r(batch, n, 2 * n),
        "eta": torch.rand(batch, 1, generator=g, dtype=torch.float64),
        "target_mean": r(batch, n),
        "afferent_mean": r(batch, 2 * n),
    }
    inputs = {"target": r(batch, n), "afferents": r(batch, 2 * n), "mu": torch.zeros(batch, 1, dtype=torch.float64)}
    return state, inputs


def test_printed_rule_is_the_default():
    state, inputs = state_and_inputs()
    plain = ReflexPlasticity(3).derivative(state, inputs)["w"]
    centred = inputs["afferents"] - state["afferent_mean"]
    error = inputs["target"] - state["target_mean"] - torch.einsum("bik,bk->bi", state["w"], centred)
    expected = state["eta"].unsqueeze(-1) * error.unsqueeze(-1) * centred.unsqueeze(-2)
    torch.testing.assert_close(plain, expected, rtol=1e-12, atol=1e-12)


def test_decay_pulls_towards_homosynaptic_weights():
    state, inputs = state_and_inputs()
    plain = ReflexPlasticity(3).derivative(state, inputs)["w"]
    decayed = ReflexPlasticity(3, decay=0.2).derivative(state, inputs)["w"]
    eta = state["eta"].unsqueeze(-1)
    torch.testing.assert_close(decayed - plain, -0.2 * eta * (state["w"] - homosynaptic_weights(3)), rtol=1e-12, atol=0)


def test_norm_bound_fades_the_change_and_pulls_rows_back():
    state, inputs = state_and_inputs()
    plain = ReflexPlasticity(3).derivative(state, inputs)["w"]
    w = state["w"]
    norm = torch.linalg.vector_norm(w, dim=-1, keepdim=True)
    bound = float(norm.median())  # some rows inside the bound, some beyond
    bounded = ReflexPlasticity(3, max_norm=bound, tau_eta=8.0).derivative(state, inputs)["w"]
    eta = state["eta"].unsqueeze(-1)
    expected = plain * (1 - norm / bound).clamp(min=0) - eta * (norm - bound).clamp(min=0) * w / (norm * 8.0)
    torch.testing.assert_close(bounded, expected, rtol=1e-12, atol=1e-12)
    # at or beyond the bound a row only moves back towards it
    beyond = (norm >= bound).squeeze(-1)
    radial = (bounded * w).sum(-1)
    assert bool((radial[beyond] <= 0).all())
    torch.testing.assert_close(bounded[~beyond], (plain * (1 - norm / bound))[~beyond])
    # nothing moves while learning is off (gain 0)
    off = ReflexPlasticity(3, max_norm=bound, decay=1.0, gain=0.0).derivative(state, inputs)["w"]
    assert bool((off == 0).all())


def test_norm_bound_holds_while_learning_pushes_outwards():
    """A learning signal that would drive the weights far past the bound (a target the afferents
    can only match with large weights) leaves every row within it, integrated by forward Euler."""
    state, inputs = state_and_inputs()
    inputs = {**inputs, "target": 30 * inputs["target"]}
    block = ReflexPlasticity(3, max_norm=4.0)
    w = homosynaptic_weights(3).expand(2, -1, -1).clone()
    for _ in range(2000):
        dw = block.derivative({**state, "w": w}, inputs)["w"]
        w = w + 0.01 * dw
    assert float(torch.linalg.vector_norm(w, dim=-1).max()) <= 4.0 + 1e-9


def test_bounds_reject_bad_values():
    with pytest.raises(ValueError, match="decay"):
        ReflexPlasticity(3, decay=-1.0)
    with pytest.raises(ValueError, match="max_norm"):
        ReflexPlasticity(3, max_norm=0.0)
    assert not ReflexPlasticity(3).bounded
