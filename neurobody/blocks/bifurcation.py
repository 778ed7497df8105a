"""Performance-driven feedback bifurcation, eqs (8)-(10).

The bifurcation parameter ``mu`` follows a decreasing sigmoid of the ratio of the actual to the
desired performance, and sets the CPGs' control parameter ``z``:

    z = z_stable - z_span mu H(mu - eps)                          (8)
    tau_mu dmu/dt = -mu + G(E / E_d),  G(x) = 1 / (1 + e^(16x - 8))  (9)
    tau_d dE_d/dt = -E_d + E                                       (10)

Eq (10)'s ``tau_d`` is asymmetric; two readings (``ed_rule``):

* ``"text"`` (default): the text says the desired performance decreases five-fold more slowly
  than it increases (a ratchet), and section 4.1 gives ``tau_d = 25T = 5 tau_E``: ``tau_d =
  tau_E`` while ``E > E_d`` (rising) and ``5 tau_E`` while ``E < E_d`` (falling).
* ``"printed"``: ``tau_d = tau_E (4 H(dE_d/dt) + 1)``, i.e. ``5 tau_E`` while rising and ``tau_E``
  while falling. Since ``tau_d > 0``, ``sign(dE_d/dt) = sign(E - E_d)``.

``ed_ratio`` is that factor between the slow and the fast direction (5 as printed: ``tau_d =
tau_E (1 + (ed_ratio - 1) H(.))``); a larger one under the text's reading keeps the aspiration set by
past good patterns for longer through a stretch of poor ones (a departure when it is not 5).

``ed_floor`` (an addition, 0 = eq (10) as printed) makes eq (10) relax towards ``max(E, ed_floor)``:
the desired performance never decays below a minimum aspiration. Without it, ``E_d`` relaxes onto
the score of any stable pattern, ``E / E_d`` goes to 1 and ``mu`` to ``G(1) < epsilon``: a stable
pattern scoring below every pattern worth finding locks the search for good once ``E_d`` has decayed
onto it (``neurobody.analysis.lock``'s ``E_d*``). A floor above ``E_d*`` keeps ``E / E_d`` at such a
pattern low enough that it destabilises.

``aspiration="two_level"`` is a reading taken from the first author's later simulator (not the
printed model): two aspiration levels, an upper ``E_d`` and a lower ``E_min``, and eq (9)'s sigmoid
placed between them,

    G = 1 / (1 + exp[(k / (E_d - E_min)) (E - (E_d + E_min) / 2)])              (9')
    dE_d/dt   = (E - E_d) / tau_E                 if E >= E_d
              = mu (E - E_d) / (r tau_E)          if E <  E_d                  (10')
    dE_min/dt = (1 - mu) (E - E_min) / (r tau_E)  if E >  E_min
              = (E - E_min) / tau_E               if E <= E_min

with ``r = ed_ratio`` (50 there) and ``tau_E = T`` there. Eq (9) is the case ``E_min = 0``. The
upper level falls only while the system explores (gated by ``mu``) and keeps the memory of the best
pattern found; the lower one climbs towards ``E`` only while the system is stable, so a stable
pattern scoring below ``E_d`` lifts the sigmoid's midpoint past its own ``E``, ``G`` goes to 1 and
``mu`` rises: such a pattern is left however stable it is, which removes eq (10)'s lock by design.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..block import Block, Event, Port, TensorMap, Transition, check_positive, heaviside, register_parameters
from ._checks import check_choice
from .constants import EPS_STABLE, PERIOD, Z_STABLE
from .crossing import crossing_fraction
from .filters import lowpass

__all__ = ["ASPIRATIONS", "BifurcationController", "ED_RULES", "z_of_mu"]

#: The readings of eq (10)'s asymmetric time constant.
ED_RULES = ("text", "printed")
#: The aspiration dynamics: ``"eq10"`` (one level, eqs 9-10 as printed) or ``"two_level"`` (the
#: authors' later simulator, eqs 9'-10' of the module docstring).
ASPIRATIONS = ("eq10", "two_level")


def z_of_mu(
    mu: Tensor,
    eps_stable: Tensor | float = EPS_STABLE,
    z_stable: Tensor | float = Z_STABLE,
    z_span: Tensor | float = 0.32,
) -> Tensor:
    """Eq (8): ``z = z_stable - z_span mu H(mu - eps_stable)`` (``z_stable`` while stable)."""
    mu = torch.as_tensor(mu)
    return z_stable - z_span * mu * heaviside(mu - eps_stable)


class BifurcationController(Block):
    """The bifurcation parameter ``mu`` and the desired performance ``E_d``, eqs (8)-(10).

    Args:
        period: the CPG period ``T`` the default time constants are based on (> 0).
        tau_mu: the time constant of eq (9) (> 0; default ``T``).
        tau_e: ``tau_E`` of eq (10) (> 0; default ``5T``).
        eps_stable: the threshold ``epsilon`` of eq (8) (> 0).
        z_stable: ``z`` in the stable regime (0.73).
        z_span: how far ``z`` drops at ``mu = 1`` (0.32, down to 0.41).
        steepness: the slope of ``G`` (> 0; 16, centred at ``E / E_d = 1/2``).
        ed_rule: ``"text"`` or ``"printed"``, the reading of eq (10) (see the module docstring).
        ed_ratio: how many times slower ``E_d`` moves in eq (10)'s slow direction than in its
            fast one (>= 1; 5 as printed).
        initial_ed: ``E_d(0)`` (> 0).
        ed_floor: the minimum aspiration (>= 0; 0 = eq (10) as printed): eq (10) relaxes
            towards ``max(E, ed_floor)`` (see the module docstring; ``"eq10"`` only).
        aspiration: ``"eq10"`` (eqs 9-10) or ``"two_level"`` (eqs 9'-10', the authors' later
            simulator; ``tau_e`` is then its fast time constant and ``ed_ratio`` its slow factor).
        initial_mu: ``mu(0)`` (in [0, 1]; 0 by default, 0.5 in the authors' simulator).

    Parameters may be floats or ``[B]`` tensors.

    Ports: input ``E`` (1,); states ``mu``, ``E_d`` (1,) and, with ``"two_level"``, ``E_min``
    (1,, starting at 0); outputs ``z``, ``mu``, ``E_d`` (1,) (and ``E_min``) (state only).

    Update: events ``"enter"`` (``mu`` fell below ``eps_stable`` during the step: the system
    entered the stable regime) and ``"exit"`` (``mu`` rose to ``eps_stable`` or above), at the
    linearly interpolated time, with values ``(E_d, E)`` after the step. No state changes.
    """

    has_update = True

    def __init__(
        self,
        period: float | Tensor = PERIOD,
        tau_mu: float | Tensor | None = None,
        tau_e: float | Tensor | None = None,
        eps_stable: float | Tensor = EPS_STABLE,
        z_stable: float | Tensor = Z_STABLE,
        z_span: float | Tensor = 0.32,
        steepness: float | Tensor = 16.0,
        ed_rule: str = "text",
        ed_ratio: float | Tensor = 5.0,
        initial_ed: float | Tensor = 0.1,
        ed_floor: float | Tensor = 0.0,
        aspiration: str = "eq10",
        initial_mu: float | Tensor = 0.0,
    ) -> None:
        super().__init__()
        check_positive(period=period)
        tau_mu = period if tau_mu is None else tau_mu
        tau_e = 5 * period if tau_e is None else tau_e
        check_positive(tau_mu=tau_mu, tau_e=tau_e, eps_stable=eps_stable, steepness=steepness, initial_ed=initial_ed)
        check_choice("ed_rule", ed_rule, ED_RULES)
        check_choice("aspiration", aspiration, ASPIRATIONS)
        mu0 = torch.as_tensor(initial_mu, dtype=torch.float64)
        if not bool(torch.all((mu0 >= 0) & (mu0 <= 1))):
            raise ValueError(f"initial_mu must be in [0, 1], got {initial_mu}")
        ratio = torch.as_tensor(ed_ratio, dtype=torch.float64)
        if not bool(torch.all(torch.isfinite(ratio) & (ratio >= 1))):
            raise ValueError(f"ed_ratio must be finite and >= 1, got {ed_ratio}")
        if not bool(torch.all(torch.as_tensor(ed_floor, dtype=torch.float64) >= 0)):
            raise ValueError(f"ed_floor must be >= 0 (and finite), got {ed_floor}")
        self.ed_rule = ed_rule
        self.two_level = aspiration == "two_level"
        register_parameters(
            self,
            1,
            tau_mu=tau_mu,
            tau_e=tau_e,
            eps_stable=eps_stable,
            z_stable=z_stable,
            z_span=z_span,
            steepness=steepness,
            ed_ratio=ed_ratio,
            initial_ed=initial_ed,
            ed_floor=ed_floor,
            initial_mu=initial_mu,
        )
        levels = ("E_d", "E_min") if self.two_level else ("E_d",)
        self.state_ports = (Port("mu", (1,)),) + tuple(Port(name, (1,)) for name in levels)
        self.input_ports = (Port("E", (1,)),)
        self.output_ports = tuple(Port(name, (1,), feedthrough=False) for name in ("z", "mu") + levels)

    def sigmoid(self, ratio: Tensor) -> Tensor:
        """``G`` of eq (9): ``1 / (1 + exp(k x - k/2))``, decreasing from 1 to 0."""
        return torch.sigmoid(self.steepness / 2 - self.steepness * ratio)

    def sigmoid_between(self, e: Tensor, e_min: Tensor, e_d: Tensor) -> Tensor:
        """``G`` of eq (9'): the sigmoid between the two levels, ``1 / (1 + exp[(k / (E_d -
        E_min)) (E - (E_d + E_min) / 2)])``; eq (9) at ``E_min = 0``."""
        return torch.sigmoid(self.steepness * ((e_d + e_min) / 2 - e) / (e_d - e_min))

    def aspiration(self, e: Tensor) -> Tensor:
        """What eq (10) relaxes ``E_d`` towards: ``max(E, ed_floor)`` (``E`` without a floor)."""
        return torch.maximum(e, self.ed_floor)

    def tau_d(self, state: TensorMap, inputs: TensorMap) -> Tensor:
        """Eq (10)'s asymmetric time constant under the chosen ``ed_rule``."""
        rising = heaviside(self.aspiration(inputs["E"]) - state["E_d"])
        slow = 1.0 - rising if self.ed_rule == "text" else rising
        return self.tau_e * (1.0 + (self.ed_ratio - 1.0) * slow)

    def derivative(self, state: TensorMap, inputs: TensorMap) -> dict[str, Tensor]:
        mu, e_d, e = state["mu"], state["E_d"], inputs["E"]
        if self.two_level:
            return self._two_level(mu, e_d, state["E_min"], e)
        return {
            "mu": lowpass(mu, self.sigmoid(e / e_d), self.tau_mu),
            "E_d": lowpass(e_d, self.aspiration(e), self.tau_d(state, inputs)),
        }

    def _two_level(self, mu: Tensor, e_d: Tensor, e_min: Tensor, e: Tensor) -> dict[str, Tensor]:
        """Eqs (9')-(10'): the upper level rises fast and falls ``ed_ratio`` times slower, gated by
        ``mu``; the lower one falls fast and rises slowly, gated by ``1 - mu``."""
        fast, slow = self.tau_e, self.tau_e * self.ed_ratio
        above_max = e >= e_d
        above_min = e > e_min
        return {
            "mu": lowpass(mu, self.sigmoid_between(e, e_min, e_d), self.tau_mu),
            "E_d": torch.where(above_max, lowpass(e_d, e, fast), mu * lowpass(e_d, e, slow)),
            "E_min": torch.where(above_min, (1.0 - mu) * lowpass(e_min, e, slow), lowpass(e_min, e, fast)),
        }

    def state_output(self, state: TensorMap) -> dict[str, Tensor]:
        mu = state["mu"]
        out = {"z": z_of_mu(mu, self.eps_stable, self.z_stable, self.z_span), "mu": mu, "E_d": state["E_d"]}
        if self.two_level:
            out["E_min"] = state["E_min"]
        return out

    def initial_state(self, batch: int, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
        zeros = torch.zeros(batch, 1, dtype=dtype, device=device)
        state = {
            "mu": zeros + self.initial_mu.to(dtype=dtype, device=device),
            "E_d": zeros + self.initial_ed.to(dtype=dtype, device=device),
        }
        if self.two_level:
            state["E_min"] = zeros.clone()
        return state

    def update(self, step: Transition) -> tuple[dict[str, Tensor], dict[str, Event]]:
        """The events ``enter`` and ``exit`` where ``mu`` crosses eq (8)'s threshold ``eps`` in
        the step, at the linearly interpolated time, with ``(E_d, E)`` after it; no state changes."""
        mu0, mu1 = step.before["mu"][:, 0], step.after["mu"][:, 0]
        eps = self.eps_stable.reshape(-1)
        time = step.t + step.dt * crossing_fraction(mu0, mu1, eps)
        values = torch.stack([step.after["E_d"][:, 0], step.inputs_after["E"][:, 0]], dim=1)
        stable0, stable1 = mu0 < eps, mu1 < eps
        events = {
            "enter": Event(mask=~stable0 & stable1, time=time, values=values),
            "exit": Event(mask=stable0 & ~stable1, time=time, values=values),
        }
        return {}, events
