"""Muscle spindle afferents, eqs (18)-(19), the Golgi tendon organ signal of section 3.2, and
sensor noise on the afferents (beyond the paper)."""

from __future__ import annotations

import torch
from torch import Tensor

from ..block import Block, Port, TensorMap, check_positive, register_parameters
from ._checks import check_count
from .noise import OrnsteinUhlenbeck

__all__ = ["MuscleAfferents", "SensorNoise", "golgi_tension"]


def golgi_tension(stiffness: Tensor, k0: Tensor | float, length: Tensor, rest_length: Tensor | float) -> Tensor:
    """The Ib signal ``S^Ib = (k / k0) ((l - r) / r)``: the muscle's normalised tension (section 3.2)."""
    return (stiffness / k0) * ((length - rest_length) / rest_length)


class MuscleAfferents(Block):
    """Group Ia and II spindle afferents of ``n`` muscles, eqs (18)-(19).

    ``S^Ia = sgn(v) sqrt(|v| / scale_length)`` (stretch velocity) and ``S^II = (l -
    reference_length) / scale_length`` (stretch). The paper uses the rest length ``r`` for both
    (``r = 1``); with pre-stretched muscles the equilibrium length is the other reading of the
    reference, so the two are separate parameters (float, ``[B]`` or ``[B, n]``).

    Ports: inputs ``length``, ``velocity`` (n,); outputs ``ia``, ``ii`` (n,) and ``afferents``
    (2n,), interleaved ``(Ia_1, II_1, Ia_2, II_2, ...)`` as eq (19)'s ``j = ceil(p / 2)``
    (feedthrough).
    """

    def __init__(self, n: int, reference_length: float | Tensor = 1.0, scale_length: float | Tensor = 1.0) -> None:
        super().__init__()
        check_count(n=n)
        check_positive(scale_length=scale_length)
        register_parameters(self, n, reference_length=reference_length, scale_length=scale_length)
        self.input_ports = (Port("length", (n,)), Port("velocity", (n,)))
        self.output_ports = (Port("ia", (n,)), Port("ii", (n,)), Port("afferents", (2 * n,)))

    def output(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        v = inputs["velocity"]
        ia = torch.sign(v) * torch.sqrt(v.abs() / self.scale_length)
        ii = (inputs["length"] - self.reference_length) / self.scale_length
        return {"ia": ia, "ii": ii, "afferents": torch.stack([ia, ii], dim=-1).flatten(-2)}


class SensorNoise(OrnsteinUhlenbeck):
    """Sensor noise on the spindle afferents of ``n`` muscles (beyond the paper): an
    Ornstein-Uhlenbeck process per afferent (:class:`~neurobody.blocks.noise.OrnsteinUhlenbeck`,
    ``2n`` channels, its arguments) added to eq (19)'s ``S``, so that every reader of the
    afferents (the alpha neurons of eq 17, the SAMs of eqs 4-7, the plasticity of eqs 11-12)
    reads the same noisy measurement.

    Ports: input ``afferents`` (2n,) (interleaved as :class:`MuscleAfferents`'); outputs
    ``afferents`` (2n,) and its ``ia``, ``ii`` (n,) (feedthrough), and ``noise`` (2n,).
    """

    def __init__(self, n: int, sigma: float | Tensor, theta: float | Tensor, dt: float, seed: int | Tensor = 0) -> None:
        check_count(n=n)
        super().__init__(2 * n, sigma, theta, dt, seed)
        self.input_ports = (Port("afferents", (2 * n,)),)
        self.output_ports += (Port("afferents", (2 * n,)), Port("ia", (n,)), Port("ii", (n,)))

    def output(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        noisy = inputs["afferents"] + state["eta"]
        return {"afferents": noisy, "ia": noisy[..., 0::2], "ii": noisy[..., 1::2]}
