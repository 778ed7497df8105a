"""Phase differences of the CPG oscillators, measured as in section 4.1.

The phase of oscillator ``j`` is the angle of its centred state, ``theta_j = wrap(atan2(y_j, x_j)
+ offset)`` (:func:`~neurobody.blocks.cpg.phase_angle`). Oscillator ``j`` crosses its zero phase
from ``0-`` to ``0+`` in a step when ``theta_before < 0 <= theta_after`` and ``theta_after -
theta_before < pi`` (which excludes the wrap from ``+pi`` to ``-pi``), at the linearly
interpolated time ``t + f dt``, ``f = -theta_before / (theta_after - theta_before)``.

The phase differences ``phi_1j`` (``j = 2..n``) are updated whenever oscillator 1 crosses its zero
phase. Convention: ``phi_1j = theta_j - theta_1``, positive when oscillator ``j`` leads. Two
definitions (``definition``):

* ``"angle"`` (default): ``phi_1j = theta_j`` at oscillator 1's crossing (where ``theta_1 = 0``),
  interpolated along the shortest arc, ``wrap(theta_j_before + f wrap(theta_j_after -
  theta_j_before))``; valid from oscillator 1's first crossing.
* ``"timing"``: ``phi_1j = wrap(2 pi (t_1 - t_j) / T_1)`` with ``t_1`` the crossing time of
  oscillator 1, ``t_j`` oscillator ``j``'s last crossing (at or before it, or in the same step)
  and ``T_1`` the interval between oscillator 1's last two crossings; valid once ``T_1`` is known
  and every oscillator has crossed.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ..block import Block, Event, Port, TensorMap, register_parameters
from ._checks import check_choice, check_count
from .cpg import phase_angle, wrap_angle
from .crossing import crossing_fraction

__all__ = ["PhaseMonitor", "DEFINITIONS", "NEVER"]

#: The definitions of the phase difference.
DEFINITIONS = ("angle", "timing")
#: ``last_cross`` of an oscillator that has not crossed yet (finite: the simulator rejects
#: non-finite state); any real crossing time is later.
NEVER = -1e9


class PhaseMonitor(Block):
    """Phase differences of ``n`` oscillators relative to the first (section 4.1).

    Args:
        n: number of oscillators (>= 2).
        definition: ``"angle"`` or ``"timing"`` (see the module docstring).
        offset: the phase offset of :func:`~neurobody.blocks.cpg.phase_angle` (float or ``[B]``).

    Ports: inputs ``x``, ``y`` (n,) (the centred CPG state); discrete states ``phi`` (n-1,),
    ``valid`` (1,) (0 until the first valid update, then 1), ``last_cross`` (n,) (each
    oscillator's last zero-phase crossing time, :data:`NEVER` before the first) and ``period``
    (1,) (oscillator 1's last period, 0 until known); outputs ``phi`` (n-1,), ``valid`` (1,)
    (state only).

    Update: the event ``"phase"`` at each valid update, at oscillator 1's crossing time, with
    the new ``phi`` as values.
    """

    has_update = True

    def __init__(self, n: int, definition: str = "angle", offset: float | Tensor = math.pi) -> None:
        super().__init__()
        check_count(minimum=2, n=n)
        check_choice("definition", definition, DEFINITIONS)
        self.definition = definition
        register_parameters(self, n, offset=offset)
        self.state_ports = (
            Port("phi", (n - 1,), discrete=True),
            Port("valid", (1,), discrete=True),
            Port("last_cross", (n,), discrete=True),
            Port("period", (1,), discrete=True),
        )
        self.input_ports = (Port("x", (n,)), Port("y", (n,)))
        self.output_ports = (Port("phi", (n - 1,), feedthrough=False), Port("valid", (1,), feedthrough=False))

    def state_output(self, state: TensorMap) -> dict[str, Tensor]:
        return {"phi": state["phi"], "valid": state["valid"]}

    def initial_state(self, batch: int, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
        state = super().initial_state(batch, dtype, device)
        return {**state, "last_cross": torch.full_like(state["last_cross"], NEVER)}

    def update(
        self,
        before: TensorMap,
        after: TensorMap,
        inputs_before: TensorMap,
        inputs_after: TensorMap,
        t: Tensor,
        dt: float,
    ) -> tuple[dict[str, Tensor], dict[str, Event]]:
        theta0 = phase_angle(inputs_before["x"], inputs_before["y"], self.offset)
        theta1 = phase_angle(inputs_after["x"], inputs_after["y"], self.offset)
        crossed = (theta0 < 0) & (theta1 >= 0) & (theta1 - theta0 < math.pi)
        frac = crossing_fraction(theta0, theta1, 0.0)
        t_cross = torch.as_tensor(t).reshape(-1, 1) + dt * frac
        last_cross = torch.where(crossed, t_cross, before["last_cross"])
        first = crossed[:, :1]
        t_first = t_cross[:, :1]
        had_crossed = before["last_cross"][:, :1] > NEVER
        period = torch.where(first & had_crossed, t_first - before["last_cross"][:, :1], before["period"])
        if self.definition == "angle":
            phi = wrap_angle(theta0[:, 1:] + frac[:, :1] * wrap_angle(theta1[:, 1:] - theta0[:, 1:]))
            ok = first
        else:
            known = period > 0
            phi = wrap_angle(2 * math.pi * (t_first - last_cross[:, 1:]) / torch.where(known, period, 1.0))
            ok = first & known & (last_cross[:, 1:] > NEVER).all(dim=1, keepdim=True)
        phi = torch.where(ok, phi, before["phi"])
        valid = torch.where(ok, torch.ones_like(before["valid"]), before["valid"])
        new = {"phi": phi, "valid": valid, "last_cross": last_cross, "period": period}
        return new, {"phase": Event(mask=ok[:, 0], time=t_first[:, 0], values=phi)}
