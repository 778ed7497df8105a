"""Performance signals: the phase landscape of section 4.1 (eqs 20-23) and the robots' speed (eqs 24-25)."""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch
from torch import Tensor

from ..block import Block, Port, TensorMap, check_positive, register_parameters
from ._checks import check_count
from .constants import PERIOD
from .filters import lowpass

__all__ = ["PAPER_CENTERS", "PAPER_HEIGHTS", "landscape", "torus_distance", "LandscapePerformance", "SpeedPerformance"]

#: The peaks A, B, C, D of Figure 5 in (phi_12, phi_13).
PAPER_CENTERS = ((-1.4, -1.3), (-1.9, 1.5), (1.5, -1.9), (1.8, 1.8))
#: Their heights m_i.
PAPER_HEIGHTS = (1.0, 0.8, 0.6, 0.4)


def torus_distance(phi: Tensor, center: Tensor) -> Tensor:
    """Eqs (21)-(22) per axis: ``min(2 pi - |phi - c|, |phi - c|)`` for phases in ``[-pi, pi]``."""
    d = (phi - center).abs()
    return torch.minimum(2 * math.pi - d, d)


def landscape(phi: Tensor, centers: Tensor, heights: Tensor, variance: Tensor | float) -> Tensor:
    """The Gaussian-mixture performance ``P`` of eq (20) on the torus.

    Args:
        phi: phase differences ``[..., d]``.
        centers: the Gaussians' means ``[K, d]`` (or broadcastable ``[..., K, d]``).
        heights: their maxima ``m_i``, ``[K]`` (or ``[..., K]``).
        variance: ``sigma^2``, a float or broadcastable to ``[..., K]``.

    Returns:
        ``P`` of shape ``[...]``.
    """
    d2 = torus_distance(phi.unsqueeze(-2), centers).square().sum(dim=-1)
    return (heights * torch.exp(-d2 / (2 * variance))).sum(dim=-1)


class LandscapePerformance(Block):
    """The performance of a phase pattern on a Gaussian landscape, eqs (20)-(23).

    ``P = valid * landscape(phi)`` (``P = 0`` until the first phase measurement) and ``tau_e
    dE/dt = -E + P``.

    Args:
        centers: the Gaussians' means, ``K`` tuples of ``d`` phases (``d = n - 1`` for ``n`` CPGs),
            or ``[B, K, d]``: a map per batch element.
        heights: their maxima, ``K`` values (or ``[B, K]``).
        variance: ``sigma^2`` (> 0; float, ``[B]``, or ``[B, K]`` per Gaussian).
        tau_e: the time constant of eq (23) (> 0; float or ``[B]``).

    Ports: inputs ``phi`` (d,), ``valid`` (1,); state ``E`` (1,); outputs ``E`` (1,) (state only)
    and ``P`` (1,) (feedthrough).
    """

    def __init__(
        self,
        centers: Sequence[Sequence[float]] = PAPER_CENTERS,
        heights: Sequence[float] = PAPER_HEIGHTS,
        variance: float | Tensor = 0.4,
        tau_e: float | Tensor = 5 * PERIOD,
    ) -> None:
        super().__init__()
        c = torch.as_tensor(centers, dtype=torch.float64)
        h = torch.as_tensor(heights, dtype=torch.float64)
        # a leading batch dimension of 1: shared by the batch, and not mistaken for a batch size
        c = c.unsqueeze(0) if c.dim() == 2 else c
        h = h.unsqueeze(0) if h.dim() == 1 else h
        if c.dim() != 3 or c.shape[1] == 0 or c.shape[2] == 0:
            raise ValueError(
                "centers must be a non-empty sequence of equal-length phase tuples [K, d] (or per batch"
                f" element [B, K, d]), got shape {tuple(torch.as_tensor(centers).shape)}"
            )
        if h.dim() != 2 or h.shape[1] != c.shape[1]:
            raise ValueError(
                f"heights must give one value per center ({c.shape[1]}; [K] or [B, K]), got shape"
                f" {tuple(torch.as_tensor(heights).shape)}"
            )
        if not (bool(torch.isfinite(c).all()) and bool(torch.isfinite(h).all())):
            raise ValueError(f"centers and heights must be finite, got {c.tolist()} and {h.tolist()}")
        check_positive(variance=variance, tau_e=tau_e)
        k, d = c.shape[1:]
        self.register_per_system("centers", c)
        self.register_per_system("heights", h)
        register_parameters(self, k, variance=variance)
        register_parameters(self, None, tau_e=tau_e)
        self.state_ports = (Port("E", (1,)),)
        self.input_ports = (Port("phi", (d,)), Port("valid", (1,)))
        self.output_ports = (Port("E", (1,), feedthrough=False), Port("P", (1,)))

    def output(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        p = landscape(inputs["phi"], self.centers, self.heights, self.variance).unsqueeze(-1)
        return {"P": inputs["valid"] * p}

    def state_output(self, state: TensorMap) -> dict[str, Tensor]:
        return {"E": state["E"]}

    def derivative(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        return {"E": lowpass(state["E"], self.output(state, inputs)["P"], self.tau_e)}


class SpeedPerformance(Block):
    """The robots' performance, eqs (24)-(25): ``E = scale ||v_bar||``, ``tau_E dv_bar/dt = v - v_bar``.

    With ``tau_stroke`` (an addition, not in the paper), ``E`` is that speed low-passed a second
    time, ``tau_stroke dE/dt = scale ||v_bar|| - E``, before it reaches eqs (9)-(10): a body
    whose speed swings within each stroke makes ``||v_bar||`` ripple at the stroke rate, eq (10)'s
    ratchet lifts ``E_d`` to the ripple's peaks and ``E / E_d`` then dips below 1 every stroke,
    which holds ``mu`` above the stable threshold (``docs/robots_at_scale.md``). A first-order
    filter of ``tau_stroke = T`` scales a ripple of period ``T`` by ``1 / sqrt(1 + 4 pi^2)``
    (0.16).

    Args:
        dim: the dimension of the centre-of-mass velocity.
        tau_e: the averaging time constant (> 0; ``5T``; float or ``[B]``).
        scale: multiplies ``E`` (float or ``[B]``; an addition, 1 in the paper).
        tau_stroke: the second low-pass's time constant (> 0; float or ``[B]``; ``None``: no second
            low-pass, eqs (24)-(25) as printed).

    Ports: input ``com_vel`` (dim,); state ``v_mean`` (dim,), starting at 0, and with
    ``tau_stroke`` ``E`` (1,), starting at 0; output ``E`` (1,) (state only).
    """

    def __init__(
        self,
        dim: int = 2,
        tau_e: float | Tensor = 5 * PERIOD,
        scale: float | Tensor = 1.0,
        tau_stroke: float | Tensor | None = None,
    ) -> None:
        super().__init__()
        check_count(dim=dim)
        check_positive(tau_e=tau_e)
        register_parameters(self, None, tau_e=tau_e, scale=scale)
        self.filtered = tau_stroke is not None
        states = [Port("v_mean", (dim,))]
        if self.filtered:
            check_positive(tau_stroke=tau_stroke)
            register_parameters(self, None, tau_stroke=tau_stroke)
            states.append(Port("E", (1,)))
        self.state_ports = tuple(states)
        self.input_ports = (Port("com_vel", (dim,)),)
        self.output_ports = (Port("E", (1,), feedthrough=False),)

    def speed(self, state: TensorMap) -> Tensor:
        """Eq (25): ``scale ||v_bar||`` ``[B, 1]``."""
        return self.scale * torch.linalg.vector_norm(state["v_mean"], dim=-1, keepdim=True)

    def derivative(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        out = {"v_mean": lowpass(state["v_mean"], inputs["com_vel"], self.tau_e)}
        if self.filtered:
            out["E"] = lowpass(state["E"], self.speed(state), self.tau_stroke)
        return out

    def state_output(self, state: TensorMap) -> dict[str, Tensor]:
        return {"E": state["E"] if self.filtered else self.speed(state)}
