"""First-order low-pass filters (leaky integrators), the building block of every running average.

The paper writes each running average as ``tau dx_bar/dt = -x_bar + x`` (after eq 7, eq 12,
eq 23, eq 25); :func:`lowpass` is that right-hand side and every block uses it.
"""

from __future__ import annotations

from torch import Tensor

from ..block import Block, Port, TensorMap, check_positive, register_parameters
from ._checks import check_count

__all__ = ["lowpass", "LowPass"]


def lowpass(y: Tensor, u: Tensor, tau: Tensor | float) -> Tensor:
    """dy/dt of ``tau dy/dt = u - y``."""
    return (u - y) / tau


class LowPass(Block):
    """``n`` independent low-pass filters ``tau dy/dt = u - y``, starting at ``y(0) = u(0)``.

    Args:
        n: number of channels.
        tau: time constant (> 0; float, ``[B]`` or ``[B, n]``).

    Ports: input ``u`` (n,); state ``y`` (n,); output ``y`` (n,) (state only).
    """

    def __init__(self, n: int, tau: float | Tensor) -> None:
        super().__init__()
        check_count(n=n)
        check_positive(tau=tau)
        register_parameters(self, n, tau=tau)
        self.state_ports = (Port("y", (n,)),)
        self.input_ports = (Port("u", (n,)),)
        self.output_ports = (Port("y", (n,), feedthrough=False),)

    def derivative(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        return {"y": lowpass(state["y"], inputs["u"], self.tau)}

    def state_output(self, state: TensorMap) -> dict[str, Tensor]:
        return {"y": state["y"]}

    def refine_initial_state(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        return {"y": inputs["u"].clone()}
