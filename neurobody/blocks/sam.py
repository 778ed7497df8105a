"""Sensor adaptation module (SAM): homeostatic calibration of a CPG's sensory input, eqs (4)-(7).

For each muscle the raw sensor signal ``s`` is mapped linearly to the CPG input

    s = ib_sign S^Ib + w_s (S^Ia + S^II)                (4)
    I = (s - s_bar) e^A + (s_bar + B)                    (5)
    tau_h dA/dt = sqrt(p_bvp) - amp                      (6)
    tau_h dB/dt = -I_bar                                 (7)

so that ``I`` oscillates about zero with the isolated BVP's RMS amplitude ``sqrt(p_bvp)``. Every
bar is a low-pass filter with ``tau_h`` (``tau_h dx_bar/dt = x - x_bar``).

Readings (options):

* ``ib_sign``: eq (4) prints ``+S^Ib``; the default ``-1`` is the project's working
  configuration, autogenic Ib inhibition: the Golgi tendon organ signal (the muscle's tension)
  inhibits its own unit, the classical spinal action of Ib afferents on the homonymous muscle.
  ``ib_sign=1.0`` gives the printed equation.
* ``amplitude``: the text defines the amplitude as "the square root of the temporal average of
  the squares" of the centred signal, ``amp = sqrt(I_msq)`` with ``tau_h dI_msq/dt =
  (I - I_bar)^2 - I_msq`` (``"rms"``, the default); the printed eq (6) has no average,
  ``amp = |I - I_bar|`` (``"abs"``).
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..block import Block, Port, TensorMap, check_positive, register_parameters
from ._checks import check_choice, check_count
from .constants import P_BVP, PERIOD
from .filters import lowpass

__all__ = ["SAM", "AMPLITUDES"]

#: The readings of eq (6)'s amplitude.
AMPLITUDES = ("rms", "abs")


class SAM(Block):
    """``n`` sensor adaptation modules, eqs (4)-(7).

    Args:
        n: number of muscles.
        tau_h: the adaptation and averaging time constant (> 0; the paper's ``5T``).
        p_bvp: the isolated BVP's mean square output (> 0).
        ib_sign: the sign (weight) of the Ib signal in eq (4) (see the module docstring).
        spindle_weight: the weight of the spindle afferents ``S^Ia + S^II`` in eq (4).
        amplitude: ``"rms"`` or ``"abs"``, the reading of eq (6).

    Ports: inputs ``ia``, ``ii``, ``ib`` (n,); states ``A``, ``B``, ``s_mean``, ``I_mean``,
    ``I_msq`` (n,); outputs ``I`` and ``s`` (n,) (feedthrough).

    Initial state: ``A = B = 0``, ``I_msq = 0`` and ``s_mean = I_mean = s(0)``, so ``I(0) = s(0)``.
    """

    def __init__(
        self,
        n: int,
        tau_h: float | Tensor = 5 * PERIOD,
        p_bvp: float | Tensor = P_BVP,
        ib_sign: float | Tensor = -1.0,
        spindle_weight: float | Tensor = 0.6,
        amplitude: str = "rms",
    ) -> None:
        super().__init__()
        check_count(n=n)
        check_positive(tau_h=tau_h, p_bvp=p_bvp)
        check_choice("amplitude", amplitude, AMPLITUDES)
        self.amplitude = amplitude
        register_parameters(self, n, tau_h=tau_h, p_bvp=p_bvp, ib_sign=ib_sign, spindle_weight=spindle_weight)
        names = ("A", "B", "s_mean", "I_mean", "I_msq")
        self.state_ports = tuple(Port(name, (n,)) for name in names)
        self.input_ports = tuple(Port(name, (n,)) for name in ("ia", "ii", "ib"))
        self.output_ports = (Port("I", (n,)), Port("s", (n,)))

    def raw_signal(self, inputs: TensorMap) -> Tensor:
        """The raw sensor signal ``s`` of eq (4)."""
        return self.ib_sign * inputs["ib"] + self.spindle_weight * (inputs["ia"] + inputs["ii"])

    def output(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        s = self.raw_signal(inputs)
        s_mean = state["s_mean"]
        return {"I": (s - s_mean) * torch.exp(state["A"]) + (s_mean + state["B"]), "s": s}

    def derivative(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        out = self.output(state, inputs)
        i, s = out["I"], out["s"]
        deviation = i - state["I_mean"]
        if self.amplitude == "rms":
            amp = torch.sqrt(state["I_msq"].clamp_min(0.0))
        else:
            amp = deviation.abs()
        return {
            "A": (torch.sqrt(self.p_bvp) - amp) / self.tau_h,
            "B": -state["I_mean"] / self.tau_h,
            "s_mean": lowpass(state["s_mean"], s, self.tau_h),
            "I_mean": lowpass(state["I_mean"], i, self.tau_h),
            "I_msq": lowpass(state["I_msq"], deviation**2, self.tau_h),
        }

    def refine_initial_state(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        s = self.raw_signal(inputs)
        return {**state, "s_mean": s, "I_mean": s.clone()}
