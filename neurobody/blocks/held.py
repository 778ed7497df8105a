"""A value written from outside the circuit between steps and held over them (an agent's action)."""

from __future__ import annotations

import torch
from torch import Tensor

from ..block import Block, Port, TensorMap

__all__ = ["HeldInput"]


class HeldInput(Block):
    """Holds ``value`` (discrete state, changed only by whoever steps the circuit, e.g.
    :meth:`~neurobody.circuit.Circuit.assign` before each control step) and outputs it, so that
    any input port can be driven from outside: wire ``"<name>.value -> cpg.z"``.

    Args:
        shape: the per-system shape of the value (the driven input's).
        initial: the starting value, ``[B, *shape]`` or ``shape`` (default zeros).
    """

    def __init__(self, shape: tuple[int, ...], initial: Tensor | None = None) -> None:
        super().__init__()
        self.state_ports = (Port("value", tuple(shape), discrete=True),)
        self.output_ports = (Port("value", tuple(shape), feedthrough=False),)
        if initial is not None:
            initial = torch.as_tensor(initial, dtype=torch.float64)
            if initial.shape[-len(shape) :] != tuple(shape):
                raise ValueError(f"HeldInput initial value has shape {tuple(initial.shape)}, expected [B, *{shape}]")
            if initial.dim() > len(shape):
                self.register_per_system("initial", initial.clone())
            else:
                self.register_constant("initial", initial.clone())

    def initial_state(self, batch: int, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
        if not hasattr(self, "initial"):
            return super().initial_state(batch, dtype, device)
        shape = self.state_ports[0].shape
        return {"value": self.initial.to(dtype=dtype, device=device).expand(batch, *shape).clone()}

    def state_output(self, state: TensorMap) -> dict[str, Tensor]:
        return {"value": state["value"]}
