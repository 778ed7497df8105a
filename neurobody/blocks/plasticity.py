"""Reflex weight learning, eqs (11)-(12): the LMS rule of Doya & Yoshizawa (1992).

    dw_ij/dt = eta {(alpha_i - alpha_bar_i) - sum_k w_ik (S_k - S_bar_k)} (S_j - S_bar_j)   (11)
    tau_eta deta/dt = -eta + H(eps - mu)                                               (12)

with running averages ``tau_h dx_bar/dt = x - x_bar``: the weights make the centred afferent sum
``w (S - S_bar)`` track the centred target, and learning switches on smoothly while the system
is in the stable regime (``mu < eps``).

Readings: the printed target is the motor output ``alpha``; the architecture may wire another
signal (e.g. the CPG drive) into ``target``. ``gain`` (an addition, 1 in the paper) multiplies
``dw/dt`` so that basic (``gain = 0``) and learning systems can share one batch.

Bounded learning (additions; eq 11 as printed lets the weights grow without bound): while
learning is on, ``decay`` pulls the weights back towards the homosynaptic ones,
``- decay eta (w - w0)``; ``max_norm`` bounds each neuron's weight row: the row's change is
scaled by ``(1 - |w_i| / max_norm)^+`` (nothing is left of it at the bound), and a row beyond
the bound is pulled back, ``- eta (|w_i| - max_norm)^+ w_i / (|w_i| tau_eta)``. Both are off by default (eq 11 as
printed).
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..block import Block, Port, TensorMap, check_positive, heaviside, register_parameters
from ._checks import check_choice, check_count
from .constants import EPS_STABLE, PERIOD
from .filters import lowpass
from .motor import homosynaptic_weights

__all__ = ["LEARNING_RULES", "ReflexPlasticity"]

#: eq (11) as printed, or the authors' later least-mean-squares rule with a bias (eq 11').
LEARNING_RULES = ("eq11", "lms")


class ReflexPlasticity(Block):
    """Learning of the ``n x 2n`` reflex weights, eqs (11)-(12).

    Args:
        n: number of motor neurons.
        tau_h: the averaging time constant (> 0; ``5T``).
        tau_eta: the time constant of the learning rate, eq (12) (> 0; ``T``).
        eps_stable: the stability threshold ``epsilon`` (> 0).
        gain: multiplies ``dw/dt`` (float, ``[B]`` or ``[B, n]`` per neuron; 0 freezes the weights).
        decay: the pull towards the homosynaptic weights (>= 0, 1/s; float or ``[B]``).
        max_norm: the bound on each neuron's weight-row norm (> 0, float or ``[B]``; ``None``: none).
        rule: ``"eq11"`` (printed) or ``"lms"`` (eq 11', the module docstring).
        bias_rate: the bias's rate relative to the weights' (``"lms"`` only; >= 0).
        pull: the rate (1/s, > 0; float or ``[B]``) of the pull towards ``pull_target`` while
            exploring (module docstring; ``None``: none, and no ``pull_*`` inputs).

    ``tau_h``, ``tau_eta``, ``eps_stable``, ``decay`` and ``max_norm`` may be floats or ``[B]`` tensors.

    Ports: inputs ``target`` (n,), ``afferents`` (2n,), ``mu`` (1,); states ``w`` (n, 2n), ``eta``
    (1,), ``target_mean`` (n,), ``afferent_mean`` (2n,); output ``weights`` (n, 2n) (state only).

    With ``pull``, inputs ``pull_target`` (n, 2n) and ``pull_on`` (1,) (1 where the target holds,
    e.g. the archive's ``filled``).

    With ``"lms"`` the means are replaced by a state ``bias`` (n,), starting at 0, and an output
    ``bias`` (n,) (state only).

    Initial state: homosynaptic weights (:func:`~neurobody.blocks.motor.homosynaptic_weights`),
    ``eta = 0``, and the means at their inputs' initial values.
    """

    def __init__(
        self,
        n: int,
        tau_h: float | Tensor = 5 * PERIOD,
        tau_eta: float | Tensor = PERIOD,
        eps_stable: float | Tensor = EPS_STABLE,
        gain: float | Tensor = 1.0,
        decay: float | Tensor = 0.0,
        max_norm: float | Tensor | None = None,
        rule: str = "eq11",
        bias_rate: float | Tensor = 1.0,
        pull: float | Tensor | None = None,
    ) -> None:
        super().__init__()
        check_count(n=n)
        check_choice("rule", rule, LEARNING_RULES)
        if bool(torch.any(torch.as_tensor(bias_rate) < 0)):
            raise ValueError(f"bias_rate must be >= 0, got {bias_rate}")
        self.lms = rule == "lms"
        check_positive(tau_h=tau_h, tau_eta=tau_eta, eps_stable=eps_stable)
        if max_norm is not None:
            check_positive(max_norm=max_norm)
        if bool(torch.any(torch.as_tensor(decay) < 0)):
            raise ValueError(f"decay must be >= 0, got {decay}")
        self.n = n
        register_parameters(self, None, tau_h=tau_h, tau_eta=tau_eta, eps_stable=eps_stable)
        register_parameters(self, None, decay=decay, bias_rate=bias_rate)
        self.bounded = max_norm is not None
        if self.bounded:
            register_parameters(self, None, max_norm=max_norm)
        register_parameters(self, n, gain=gain)
        self.pulled = pull is not None
        if self.pulled:
            check_positive(pull=pull)
            register_parameters(self, None, pull=pull)
        self.register_buffer("w0", homosynaptic_weights(n)[None], persistent=False)
        means = (Port("bias", (n,)),) if self.lms else (Port("target_mean", (n,)), Port("afferent_mean", (2 * n,)))
        self.state_ports = (Port("w", (n, 2 * n)), Port("eta", (1,))) + means
        self.input_ports = (Port("target", (n,)), Port("afferents", (2 * n,)), Port("mu", (1,)))
        if self.pulled:
            self.input_ports += (Port("pull_target", (n, 2 * n)), Port("pull_on", (1,)))
        outputs = (Port("weights", (n, 2 * n), feedthrough=False),)
        self.output_ports = outputs + ((Port("bias", (n,), feedthrough=False),) if self.lms else ())

    def derivative(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        w, eta = state["w"], state["eta"]
        target, afferents = inputs["target"], inputs["afferents"]
        if self.lms:
            centred = afferents
            error = target - torch.einsum("bik,bk->bi", w, afferents) - state["bias"]
        else:
            centred = afferents - state["afferent_mean"]
            error = (target - state["target_mean"]) - torch.einsum("bik,bk->bi", w, centred)
        rate = self.gain * eta * error
        dw = rate.unsqueeze(-1) * centred.unsqueeze(-2)
        learning = (self.gain * eta).unsqueeze(-1)
        dw = dw - self.decay.unsqueeze(-1) * learning * (w - self.w0)
        if self.bounded:
            dw = self._bound(w, dw, learning)
        if self.pulled:
            exploring = (self.pull * (1.0 - eta) * inputs["pull_on"]).unsqueeze(-1) * self.gain.unsqueeze(-1)
            dw = dw - exploring * (w - inputs["pull_target"])
        out = {"w": dw, "eta": lowpass(eta, heaviside(self.eps_stable - inputs["mu"]), self.tau_eta)}
        if self.lms:
            out["bias"] = self.bias_rate * rate
        else:
            out["target_mean"] = lowpass(state["target_mean"], target, self.tau_h)
            out["afferent_mean"] = lowpass(state["afferent_mean"], afferents, self.tau_h)
        return out

    def _bound(self, w: Tensor, dw: Tensor, learning: Tensor) -> Tensor:
        """The norm bound: a row's whole change fades to nothing as its norm reaches the bound
        (so no step, however large its tangential part, carries it far past), and a row beyond
        the bound (a step's overshoot) is pulled back within ``tau_eta``."""
        norm = torch.linalg.vector_norm(w, dim=-1, keepdim=True)
        bound = self.max_norm.unsqueeze(-1)
        dw = dw * (1.0 - norm / bound).clamp(min=0.0)
        return dw - learning * (norm - bound).clamp(min=0) * w / (norm.clamp(min=1e-12) * self.tau_eta.unsqueeze(-1))

    def state_output(self, state: TensorMap) -> dict[str, Tensor]:
        return {"weights": state["w"], "bias": state["bias"]} if self.lms else {"weights": state["w"]}

    def initial_state(self, batch: int, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
        state = super().initial_state(batch, dtype, device)
        w = homosynaptic_weights(self.n).to(dtype=dtype, device=device)
        return {**state, "w": w.expand(batch, -1, -1).clone()}

    def refine_initial_state(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        if self.lms:
            return state
        return {**state, "target_mean": inputs["target"].clone(), "afferent_mean": inputs["afferents"].clone()}
