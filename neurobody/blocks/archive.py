"""An archive of the best stable visits: a Darwinian variant of eqs (11)-(12) (beyond the paper).

Sections 5-6 of the paper call its learning "like an ultra elitist evolutionary algorithm: only a
single fit member of the population directly influences the next generation": the reflex weights
carried out of a visit of the stable regime (``mu < epsilon``, eq 8) are those learnt in that one
visit, and they shape the attractor landscape the chaos explores next. The paper proposes to
"incorporate (fitness dependent) influence from a larger sample of the population". Here the
population is the circuit's past visits:

* :class:`VisitArchive` keeps the ``k`` best visits, each as its fitness (the highest ``E`` reached
  in it) and the reflex weights ``w`` of eq (11) at its end (what was learnt there), sorted best
  first; a visit that ends (``mu`` rises to ``epsilon``) enters when it beats the worst entry,
  after any entry of equal fitness, and the worst entry leaves;
* its output ``target`` is a fitness-weighted combination of the archive,
  ``sum_i p_i w_i`` (:func:`fitness_weights`: rank weights ``p_i ~ (i + 1)^(-s)`` or softmax
  weights ``p_i ~ exp(s f_i)``, ``s`` the selection pressure), which
  :class:`~neurobody.blocks.plasticity.ReflexPlasticity` (its ``pull``) relaxes the weights
  towards while the system explores;
* :func:`migrate` is the population form: batch rows grouped into islands of a few bodies, each
  row's archive receiving its ring neighbour's best visits (an island model; the caller applies
  it between runs, every migration interval, since a block never mixes systems).

Everything is discrete state changed in :meth:`VisitArchive.update`, so it is saved, resumed and
batched as any state, and the step is elementwise (no indexing by state values): the fused path
lowers it.
"""

from __future__ import annotations

import torch
from torch import Tensor

from ..block import Block, Event, Port, TensorMap, Transition, check_positive, register_parameters
from ._checks import check_choice, check_count
from .constants import EPS_STABLE
from .crossing import crossing_fraction

__all__ = ["EMPTY", "WEIGHTINGS", "VisitArchive", "fitness_weights", "insert_sorted", "migrate"]

#: the fitness of an empty archive slot (finite: the simulator rejects non-finite state)
EMPTY = -1e9
#: how the archive's fitness becomes the weights of its combination (:func:`fitness_weights`)
WEIGHTINGS = ("rank", "softmax")


def _filled(fitness: Tensor) -> Tensor:
    """1 where a slot holds a visit, 0 where it is empty (float, like ``fitness``)."""
    return (fitness > EMPTY / 2).to(fitness.dtype)


def fitness_weights(fitness: Tensor, weighting: str = "rank", pressure: float | Tensor = 1.0) -> Tensor:
    """The weights ``p_i`` of the archive's combination, summing to 1 over the filled slots (all 0
    in an empty archive).

    Args:
        fitness: ``[B, k]``, sorted best first, :data:`EMPTY` in empty slots.
        weighting: ``"rank"``: ``p_i ~ (i + 1)^(-s)`` for the ``i``-th best (``s = 0``: the mean
            of the archive; a large ``s``: the best visit alone); ``"softmax"``: ``p_i ~ exp(s
            (f_i - f_0))`` (``s`` in 1 / units of ``E``; ``s = 0``: the mean).
        pressure: the selection pressure ``s`` (>= 0; float or ``[B, 1]``).
    """
    check_choice("weighting", weighting, WEIGHTINGS)
    filled = _filled(fitness)
    if weighting == "rank":
        ranks = torch.arange(1, fitness.shape[-1] + 1, dtype=fitness.dtype, device=fitness.device)
        raw = ranks.pow(-pressure)
    else:
        raw = torch.exp(pressure * (fitness - fitness[..., :1]))
    raw = raw * filled
    return raw / raw.sum(dim=-1, keepdim=True).clamp(min=torch.finfo(raw.dtype).tiny)


def _slot_of(fitness: Tensor, candidate: Tensor) -> Tensor:
    """The slot ``[B, 1]`` a candidate takes in a best-first archive: after every entry at least
    as fit (``k``: past the last one, not kept)."""
    return (fitness >= candidate).to(fitness.dtype).sum(dim=-1, keepdim=True)


def insert_sorted(
    fitness: Tensor, members: Tensor, candidate: Tensor, member: Tensor, mask: Tensor
) -> tuple[Tensor, Tensor]:
    """Insert one candidate per row into a best-first archive where ``mask``: after every entry at
    least as fit, the entries below it moved down one slot and the last one dropped; a candidate
    no fitter than the worst entry of a full archive changes nothing.

    Args:
        fitness: ``[B, k]`` sorted best first.
        members: ``[B, k, *shape]``.
        candidate: ``[B, 1]`` the candidates' fitness.
        member: ``[B, *shape]`` the candidates.
        mask: ``[B, 1]`` bool, the rows that insert.

    Returns:
        The new ``fitness`` and ``members``.
    """
    k = fitness.shape[-1]
    slot = torch.arange(k, dtype=fitness.dtype, device=fitness.device)
    position = _slot_of(fitness, candidate)
    # elementwise (no gather by a state value): slot i keeps its entry above the position, takes
    # the candidate at it and the entry above it below it
    shifted_f = torch.cat([fitness[:, :1], fitness[:, :-1]], dim=1)
    shifted_m = torch.cat([members[:, :1], members[:, :-1]], dim=1)
    new_f = torch.where(slot < position, fitness, torch.where(slot == position, candidate, shifted_f))
    extra = (1,) * (members.dim() - 2)
    above, at = (slot < position).view(-1, k, *extra), (slot == position).view(-1, k, *extra)
    new_m = torch.where(above, members, torch.where(at, member.unsqueeze(1), shifted_m))
    keep = mask.reshape(-1, *([1] * (members.dim() - 1)))
    return torch.where(mask, new_f, fitness), torch.where(keep, new_m, members)


class VisitArchive(Block):
    """The ``k`` best visits of the stable regime and their fitness-weighted combination (module
    docstring).

    Args:
        n: the number of motor neurons (the weights are ``n x 2n``, eq 17).
        size: ``k``, the visits kept (>= 1).
        eps_stable: eq (8)'s ``epsilon``: a visit is a stretch with ``mu < epsilon`` (> 0).
        weighting: ``"rank"`` or ``"softmax"`` (:func:`fitness_weights`).
        pressure: the selection pressure (>= 0; float or ``[B]``).
        min_visit: visits shorter than this (s) are not archived (>= 0; float or ``[B]``).

    Ports: inputs ``mu`` (1,), ``E`` (1,), ``weights`` (n, 2n); discrete states ``fitness`` (k,)
    (best first, :data:`EMPTY` in empty slots), ``members`` (k, n, 2n), ``visit_best`` (1,) (the
    highest ``E`` of the visit under way), ``visit_start`` (1,) (its start time); outputs
    ``target`` (n, 2n) (``sum_i p_i w_i``, zeros while the archive is empty), ``filled`` (1,) (1
    once it holds a visit) and ``fitness`` (k,) (state only).

    Update: at a visit's end (``mu`` rises to ``epsilon``) its fitness and the weights before the
    step are inserted (:func:`insert_sorted`); the event ``"archived"`` at the interpolated
    time, values ``(fitness, slot)`` (slot ``k``: not kept).
    """

    has_update = True

    def __init__(
        self,
        n: int,
        size: int,
        eps_stable: float | Tensor = EPS_STABLE,
        weighting: str = "rank",
        pressure: float | Tensor = 1.0,
        min_visit: float | Tensor = 0.0,
    ) -> None:
        super().__init__()
        check_count(n=n, size=size)
        check_choice("weighting", weighting, WEIGHTINGS)
        check_positive(eps_stable=eps_stable)
        for name, value in (("pressure", pressure), ("min_visit", min_visit)):
            if not bool(torch.all(torch.as_tensor(value, dtype=torch.float64) >= 0)):
                raise ValueError(f"{name} must be >= 0, got {value}")
        self.n, self.size, self.weighting = n, size, weighting
        register_parameters(self, 1, eps_stable=eps_stable, pressure=pressure, min_visit=min_visit)
        self.state_ports = (
            Port("fitness", (size,), discrete=True),
            Port("members", (size, n, 2 * n), discrete=True),
            Port("visit_best", (1,), discrete=True),
            Port("visit_start", (1,), discrete=True),
        )
        self.input_ports = (Port("mu", (1,)), Port("E", (1,)), Port("weights", (n, 2 * n)))
        self.output_ports = (
            Port("target", (n, 2 * n), feedthrough=False),
            Port("filled", (1,), feedthrough=False),
            Port("fitness", (size,), feedthrough=False),
        )

    def state_output(self, state: TensorMap) -> dict[str, Tensor]:
        fitness = state["fitness"]
        p = fitness_weights(fitness, self.weighting, self.pressure)
        target = (p.unsqueeze(-1).unsqueeze(-1) * state["members"]).sum(dim=1)
        return {"target": target, "filled": _filled(fitness[:, :1]), "fitness": fitness}

    def initial_state(self, batch: int, dtype: torch.dtype, device: torch.device) -> dict[str, Tensor]:
        state = super().initial_state(batch, dtype, device)
        state["fitness"] = torch.full_like(state["fitness"], EMPTY)
        state["visit_best"] = torch.full_like(state["visit_best"], EMPTY)
        return state

    def update(self, step: Transition) -> tuple[dict[str, Tensor], dict[str, Event]]:
        before = step.before
        mu0, mu1 = step.inputs_before["mu"], step.inputs_after["mu"]
        eps = self.eps_stable
        stable0, stable1 = mu0 < eps, mu1 < eps
        when = torch.as_tensor(step.t).reshape(-1, 1) + step.dt * crossing_fraction(mu0, mu1, eps)
        entered, ended = ~stable0 & stable1, stable0 & ~stable1
        e = step.inputs_after["E"]
        best = torch.where(
            entered, e, torch.where(stable1, torch.maximum(before["visit_best"], e), before["visit_best"])
        )
        start = torch.where(entered, when, before["visit_start"])
        # a visit's fitness and weights as they were at its last stable instant
        fitness = before["visit_best"]
        kept = ended & (when - before["visit_start"] >= self.min_visit)
        new_f, new_m = insert_sorted(before["fitness"], before["members"], fitness, step.inputs_before["weights"], kept)
        slot = _slot_of(before["fitness"], fitness)
        new = {"fitness": new_f, "members": new_m, "visit_best": best, "visit_start": start}
        values = torch.cat([fitness, slot], dim=1)
        return new, {"archived": Event(mask=kept[:, 0], time=when[:, 0], values=values)}


def migrate(fitness: Tensor, members: Tensor, island_size: int, migrants: int = 1) -> tuple[Tensor, Tensor]:
    """The island model's migration: the batch's rows in islands of ``island_size`` consecutive
    rows, each row's archive receiving the ``migrants`` best visits of the row before it in its
    island (a ring: the first row receives the last's), each inserted as :func:`insert_sorted`
    inserts a visit (an empty slot migrates nothing, and a visit the receiver holds already, known
    by its fitness, is not duplicated).

    Args:
        fitness: ``[B, k]`` best first (``B`` a multiple of ``island_size``).
        members: ``[B, k, *shape]``.
        island_size: bodies per island (>= 1; 1: nothing moves).
        migrants: visits sent per row (1 <= migrants <= k).

    Returns:
        The new ``fitness`` and ``members``.

    Raises:
        ValueError: ``B`` not a multiple of ``island_size``, or ``migrants`` out of range.
    """
    b, k = fitness.shape
    check_count(island_size=island_size, migrants=migrants)
    if b % island_size:
        raise ValueError(f"the batch of {b} rows does not split into islands of {island_size}")
    if migrants > k:
        raise ValueError(f"migrants must be at most the archive's size {k}, got {migrants}")
    rows = torch.arange(b, device=fitness.device)
    source = rows // island_size * island_size + (rows % island_size - 1) % island_size
    # every sender's best, read before any row receives (a synchronous migration)
    sent_f, sent_m = fitness[source, :migrants], members[source, :migrants]
    for j in range(migrants):
        candidate = sent_f[:, j : j + 1]
        # a visit the receiver holds already (one that went round the ring) is not duplicated
        new = (candidate > EMPTY / 2) & ~(fitness == candidate).any(dim=-1, keepdim=True)
        fitness, members = insert_sorted(fitness, members, candidate, sent_m[:, j], new)
    return fitness, members
