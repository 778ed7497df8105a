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
* ``"maxima"`` (a reading from the first author's later simulator, not the printed text): events
  at each oscillator's maximum of ``x`` (``dx/dt`` crossing from ``>= 0`` to ``< 0``; its time
  from the parabola through three samples). When the last ``n`` maxima were made by ``n``
  different oscillators, the phases are updated at the oldest of them, ``t_m = min_j t_j``: each
  oscillator's phase there is interpolated between its last two maxima, ``theta_j = 2 pi (t_m -
  t'_j) / (t_j - t'_j)``, and ``phi_1j = wrap(theta_j - theta_1)``. The update (and the event,
  at the latest maximum) comes at any oscillator's maximum, not only oscillator 1's.

In every definition the phases, and so eq (20)'s ``P`` computed from them, change only at an
update and are held between updates.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from ..block import Block, Event, Port, TensorMap, Transition, register_parameters
from ._checks import check_choice, check_count
from .cpg import phase_angle, wrap_angle
from .crossing import crossing_fraction

__all__ = ["PhaseMonitor", "DEFINITIONS", "NEVER"]

#: The definitions of the phase difference.
DEFINITIONS = ("angle", "timing", "maxima")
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
    (1,) (oscillator 1's last period, 0 until known); with ``"maxima"`` ``last_cross`` holds each
    oscillator's last maximum time and two more discrete states, ``prev_cross`` (n,) (the one
    before) and ``x_prev`` (n,) (``x`` one step back); outputs ``phi`` (n-1,), ``valid`` (1,)
    (state only).

    Update: the event ``"phase"`` at each valid update, at oscillator 1's crossing time (with
    ``"maxima"``: at the latest maximum), with the new ``phi`` as values.
    """

    has_update = True

    def __init__(self, n: int, definition: str = "angle", offset: float | Tensor = math.pi) -> None:
        super().__init__()
        check_count(minimum=2, n=n)
        check_choice("definition", definition, DEFINITIONS)
        self.definition = definition
        register_parameters(self, n, offset=offset)
        ports = ["phi", "valid", "last_cross", "period"] + (["prev_cross", "x_prev"] if definition == "maxima" else [])
        sizes = {"phi": n - 1, "valid": 1, "period": 1}
        self.state_ports = tuple(Port(name, (sizes.get(name, n),), discrete=True) for name in ports)
        self.input_ports = (Port("x", (n,)), Port("y", (n,)))
        self.output_ports = (Port("phi", (n - 1,), feedthrough=False), Port("valid", (1,), feedthrough=False))

    def state_output(self, state: TensorMap) -> dict[str, Tensor]:
        return {"phi": state["phi"], "valid": state["valid"]}

    def initial_state(self, batch: int, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
        state = super().initial_state(batch, dtype, device)
        state["last_cross"] = torch.full_like(state["last_cross"], NEVER)
        if self.definition == "maxima":
            state["prev_cross"] = torch.full_like(state["last_cross"], NEVER)
            # no maximum can be seen before two steps: x "fell" from far above into the first step
            state["x_prev"] = torch.full_like(state["last_cross"], -NEVER)
        return state

    def update(self, step: Transition) -> tuple[dict[str, Tensor], dict[str, Event]]:
        if self.definition == "maxima":
            return self._maxima(step)
        before, in0, in1 = step.before, step.inputs_before, step.inputs_after
        theta0 = phase_angle(in0["x"], in0["y"], self.offset)
        theta1 = phase_angle(in1["x"], in1["y"], self.offset)
        crossed = (theta0 < 0) & (theta1 >= 0) & (theta1 - theta0 < math.pi)
        frac = crossing_fraction(theta0, theta1, 0.0)
        t_cross = torch.as_tensor(step.t).reshape(-1, 1) + step.dt * frac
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

    def _maxima(self, step: Transition) -> tuple[dict[str, Tensor], dict[str, Event]]:
        """The ``"maxima"`` definition (module docstring): ``x`` at the step's start is a maximum
        when it rose into it and falls out of it."""
        before = step.before
        x_prev, x0, x1 = before["x_prev"], step.inputs_before["x"], step.inputs_after["x"]
        rise, fall = x0 - x_prev, x1 - x0
        peak = (rise >= 0) & (fall < 0)
        # the vertex of the parabola through the three samples, within half a step of the middle one
        offset = step.dt * (rise + fall) / (2 * torch.where(peak, rise - fall, 1.0))
        t_peak = torch.as_tensor(step.t).reshape(-1, 1) + offset
        last = torch.where(peak, t_peak, before["last_cross"])
        prev = torch.where(peak, before["last_cross"], before["prev_cross"])
        oldest = last.amin(dim=1, keepdim=True)
        distinct = (prev > NEVER).all(dim=1, keepdim=True) & (prev.amax(dim=1, keepdim=True) < oldest)
        ok = peak.any(dim=1, keepdim=True) & distinct
        span = torch.where(ok, last - prev, 1.0)
        theta = 2 * math.pi * (oldest - prev) / span
        phi = torch.where(ok, wrap_angle(theta[:, 1:] - theta[:, :1]), before["phi"])
        valid = torch.where(ok, torch.ones_like(before["valid"]), before["valid"])
        period = torch.where(
            peak[:, :1] & (before["last_cross"][:, :1] > NEVER), last[:, :1] - prev[:, :1], before["period"]
        )
        new = {"phi": phi, "valid": valid, "last_cross": last, "period": period, "prev_cross": prev, "x_prev": x0}
        latest = torch.where(peak, t_peak, torch.full_like(t_peak, NEVER)).amax(dim=1)
        return new, {"phase": Event(mask=ok[:, 0], time=latest, values=phi)}
