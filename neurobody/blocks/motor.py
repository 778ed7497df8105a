"""Alpha motor neurons, eq (17): the CPG command plus weighted spindle afferents; and motor noise
on their commands (beyond the paper)."""

from __future__ import annotations

import torch
from torch import Tensor

from ..block import Block, Port, TensorMap, register_parameters
from ._checks import check_choice, check_count
from .noise import OrnsteinUhlenbeck

__all__ = ["FEEDBACKS", "AlphaMotorNeuron", "MotorNoise", "homosynaptic_weights"]


def homosynaptic_weights(n: int) -> Tensor:
    """The basic system's reflex weights ``[n, 2n]`` (section 4.2).

    ``w_ij = 1`` if ``j div 2 == i`` else 0 (0-based): each neuron receives its own muscle's Ia
    and II afferents (interleaved as in eq 19) with unit weight.
    """
    check_count(n=n)
    return (torch.arange(2 * n).div(2, rounding_mode="floor") == torch.arange(n)[:, None]).to(torch.float64)


#: eq (17) as printed, or the authors' later error feedback (eq 17').
FEEDBACKS = ("eq17", "error")


class AlphaMotorNeuron(Block):
    """``n`` alpha motor neurons, eq (17): ``alpha_i = x_i^cpg + g sum_p w_ip S_p``.

    ``feedback="error"`` is a reading from the first author's later simulator (with the learning
    rule ``"lms"`` of :class:`~neurobody.blocks.plasticity.ReflexPlasticity`): the reflex input is
    the negative learning error, ``alpha_i = x_i^cpg + g (sum_p w_ip S_p + b_i - x_i^cpg)`` (17').

    Args:
        n: number of neurons (one per muscle).
        g: the proprioceptive gain (float, ``[B]`` or ``[B, n]``; 0.1 in section 4.1).
        feedback: ``"eq17"`` (printed) or ``"error"`` (eq 17').

    Ports: inputs ``drive`` (n,) (the CPG's ``x^cpg``), ``afferents`` (2n,) (eq 19's ``S``),
    ``weights`` (n, 2n) and, with ``"error"``, ``bias`` (n,); output ``alpha`` (n,) (feedthrough).
    """

    def __init__(self, n: int, g: float | Tensor = 0.1, feedback: str = "eq17") -> None:
        super().__init__()
        check_count(n=n)
        check_choice("feedback", feedback, FEEDBACKS)
        self.error_feedback = feedback == "error"
        register_parameters(self, n, g=g)
        ports = (Port("drive", (n,)), Port("afferents", (2 * n,)), Port("weights", (n, 2 * n)))
        self.input_ports = ports + ((Port("bias", (n,)),) if self.error_feedback else ())
        self.output_ports = (Port("alpha", (n,)),)

    def output(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        reflex = torch.einsum("bij,bj->bi", inputs["weights"], inputs["afferents"])
        if self.error_feedback:
            reflex = reflex + inputs["bias"] - inputs["drive"]
        return {"alpha": inputs["drive"] + self.g * reflex}


class MotorNoise(OrnsteinUhlenbeck):
    """Motor noise on the commands of ``n`` alpha motor neurons (beyond the paper): an
    Ornstein-Uhlenbeck process per muscle (:class:`~neurobody.blocks.noise.OrnsteinUhlenbeck`,
    its arguments) added to eq (17)'s ``alpha`` on its way to the muscle (eq 16's stiffness), so
    the neuron's own activity, which eq (11)'s learning reads, stays noiseless.

    Ports: input ``alpha`` (n,); outputs ``alpha`` (n,) (feedthrough) and ``noise`` (n,).
    """

    def __init__(self, n: int, sigma: float | Tensor, theta: float | Tensor, dt: float, seed: int | Tensor = 0) -> None:
        super().__init__(n, sigma, theta, dt, seed)
        self.input_ports = (Port("alpha", (n,)),)
        self.output_ports += (Port("alpha", (n,)),)

    def output(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        return {"alpha": inputs["alpha"] + state["eta"]}
