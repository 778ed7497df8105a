"""The desired performance E_d through an exploration run (eq 10): what the chaos lets it decay to.

A basic system locks for good when it reaches a stable pattern while ``E_d`` is below that pattern's
``E_d* = P / G^-1(mu_c)`` (:mod:`neurobody.analysis.lock`). Between stable visits ``E_d`` relaxes
towards what the chaotic search scores, so two numbers of a run say whether the lock can happen:

* :func:`chaos_score`: the map's mean over the phases a run visits while ``mu`` is high. The
  chaos's phases do not depend on the map (only ``mu``'s course does), so one run's samples score
  any map: over a long chaotic stretch ``E_d`` decays towards this, and it must stay above ``E_d*``.
* :func:`unstable_stretches`: each stretch between leaving the stable regime and entering it
  again, with ``E_d`` at both ends: a re-entry with ``E_d < E_d*`` can end on a wave for good.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from ..blocks.constants import EPS_STABLE
from ..blocks.performance import landscape

__all__ = ["Stretch", "chaos_score", "unstable_stretches"]


def chaos_score(
    phi: Tensor, mu: Tensor, centers: Tensor, heights: Tensor, variance: float, mu_min: float = 0.9
) -> tuple[float, int]:
    """The mean of eq (20)'s map over the phases sampled while ``mu > mu_min``.

    Args:
        phi: the phase differences ``[..., 2]`` (rad); mu: ``mu`` at the same samples ``[...]``.
        centers, heights, variance: the map (``[K, 2]``, ``[K]``, ``sigma^2``).
        mu_min: the samples counted are those with ``mu`` above this.

    Returns:
        The mean score and the number of samples it is taken over (``nan`` and 0 if none).
    """
    phi, mu = torch.as_tensor(phi, dtype=torch.float64), torch.as_tensor(mu, dtype=torch.float64)
    if phi.shape[:-1] != mu.shape or phi.shape[-1] != 2:
        raise ValueError(
            f"phi must be [..., 2] and mu [...] of the same samples, got {tuple(phi.shape)}, {tuple(mu.shape)}"
        )
    chaotic = phi[mu > mu_min]
    if len(chaotic) == 0:
        return float("nan"), 0
    c, h = torch.as_tensor(centers, dtype=torch.float64), torch.as_tensor(heights, dtype=torch.float64)
    return float(landscape(chaotic, c, h, float(variance)).mean()), len(chaotic)


@dataclass(frozen=True)
class Stretch:
    """One stretch of a run outside the stable regime (``mu >= eps_stable``), ended by a re-entry.

    Attributes:
        start: the first sample's time (s); duration: to the re-entry (s).
        ed_exit, ed_entry: ``E_d`` at its first sample and at the re-entry.
        mean_e: the mean ``E`` over the stretch.
    """

    start: float
    duration: float
    ed_exit: float
    ed_entry: float
    mean_e: float


def unstable_stretches(
    time: Tensor, mu: Tensor, e_d: Tensor, e: Tensor, eps_stable: float = EPS_STABLE
) -> list[Stretch]:
    """The stretches of one system's samples ``[S]`` with ``mu >= eps_stable`` that begin after a
    stable sample and end in one (a stretch still open at either end of the record is left out)."""
    time, mu, e_d, e = (torch.as_tensor(x, dtype=torch.float64).reshape(-1) for x in (time, mu, e_d, e))
    if not len(time) == len(mu) == len(e_d) == len(e):
        raise ValueError(
            f"time, mu, e_d and e must have one value per sample, got {len(time)}, {len(mu)}, {len(e_d)}, {len(e)}"
        )
    unstable = (mu >= eps_stable).to(torch.int8)
    edges = torch.diff(unstable)
    starts = (torch.nonzero(edges == 1).reshape(-1) + 1).tolist()
    ends = (torch.nonzero(edges == -1).reshape(-1) + 1).tolist()
    out = []
    for i in starts:
        j = next((k for k in ends if k > i), None)
        if j is None:
            break
        out.append(
            Stretch(
                start=float(time[i]),
                duration=float(time[j] - time[i]),
                ed_exit=float(e_d[i]),
                ed_entry=float(e_d[j]),
                mean_e=float(e[i:j].mean()),
            )
        )
    return out
