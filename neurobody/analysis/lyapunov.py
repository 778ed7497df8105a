"""The largest Lyapunov exponent by the two-trajectory (Benettin) method.

Section 4.3 describes the exploration regime as chaotic (Figure 3: quasiperiodicity, then chaos
as mu grows, and the stable regime as a point attractor of the phase map). The largest Lyapunov
exponent quantifies this: positive on a chaotic attractor, zero on a limit cycle or torus (along
the flow), negative at a stable fixed point.

Method (Benettin et al. 1980): a reference trajectory and a copy displaced by ``d0`` are
advanced together, as one batch of ``2B``; every ``renorm_every`` steps their separation ``d`` is
measured, ``log(d / d0)`` accumulated and the copy pulled back to distance ``d0`` along the same
direction. The exponent is the accumulated log over the time elapsed. Use float64: ``d0 = 1e-8``
is below float32's resolution.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from tensordict import TensorDict
from torch import Tensor

from ..live import LiveRun
from ..simulator import Simulator

__all__ = ["largest_lyapunov", "lyapunov_of_circuit"]


def largest_lyapunov(
    step_fn: Callable[[Tensor], Tensor],
    y0: Tensor,
    dt: float,
    n_steps: int,
    renorm_every: int,
    d0: float = 1e-8,
    transient_steps: int = 0,
    perturbed: Tensor | None = None,
    seed: int = 0,
) -> Tensor:
    """The largest Lyapunov exponent of each of ``B`` systems (1 / time unit of ``dt``).

    Args:
        step_fn: advances a batch of flat states ``[N, D] -> [N, D]`` by one step of ``dt``; it
            must be pure (called once per step on the ``2B`` reference and perturbed states).
        y0: the initial states ``[B, D]``.
        dt: the step.
        n_steps: the steps measured after the transient (whole multiples of ``renorm_every``
            count; a remainder is not stepped).
        renorm_every: the steps between renormalisations.
        d0: the separation kept between the two trajectories (in the norm of the perturbed
            components).
        transient_steps: steps taken first, without measuring, to reach the attractor.
        perturbed: a bool mask ``[D]`` of the components that are displaced and measured; the
            others (e.g. discrete state) evolve in each copy on their own and are never reset.
            Default: all.
        seed: the seed of the random initial direction of the displacement.

    Returns:
        ``[B]`` the mean of ``log(d / d0)`` per unit time.
    """
    if renorm_every < 1 or n_steps < renorm_every:
        raise ValueError(f"need 1 <= renorm_every <= n_steps, got renorm_every={renorm_every}, n_steps={n_steps}")
    if not d0 > 0:
        raise ValueError(f"d0 must be > 0, got {d0}")
    b, dim = y0.shape
    mask = torch.ones(dim, dtype=torch.bool, device=y0.device) if perturbed is None else perturbed.to(y0.device)
    if mask.shape != (dim,) or not bool(mask.any()):
        raise ValueError(f"perturbed must be a bool mask of shape ({dim},) with at least one component set")
    y = y0
    for _ in range(transient_steps):
        y = step_fn(y)
    gen = torch.Generator().manual_seed(seed)
    direction = torch.randn(b, int(mask.sum()), generator=gen, dtype=torch.float64).to(y)
    direction = direction / torch.linalg.vector_norm(direction, dim=1, keepdim=True)
    other = y.clone()
    other[:, mask] = y[:, mask] + d0 * direction
    y = torch.cat([y, other])
    total = torch.zeros(b, dtype=y.dtype, device=y.device)
    n_renorm = n_steps // renorm_every
    for _ in range(n_renorm):
        for _ in range(renorm_every):
            y = step_fn(y)
        ref, per = y[:b], y[b:].clone()
        growth, per[:, mask] = _renormalise(ref[:, mask], per[:, mask], d0)
        total = total + growth
        y = torch.cat([ref, per])
    return total / (n_renorm * renorm_every * dt)


def _renormalise(ref: Tensor, per: Tensor, d0: float) -> tuple[Tensor, Tensor]:
    """``log(d / d0)`` of the separation ``d`` of ``per`` from ``ref`` ``[B, D]``, and ``per``
    pulled back to distance ``d0`` along the same direction."""
    diff = per - ref
    d = torch.linalg.vector_norm(diff, dim=1).clamp_min(torch.finfo(diff.dtype).tiny)
    return torch.log(d / d0), ref + diff * (d0 / d)[:, None]


def lyapunov_of_circuit(
    simulator: Simulator,
    state: TensorDict,
    duration: float,
    renorm_time: float,
    d0: float = 1e-8,
    transient: float = 0.0,
    t0: float = 0.0,
    seed: int = 0,
) -> Tensor:
    """The largest Lyapunov exponent (1/s) of each system of a circuit run from ``state``.

    The continuous state ports are displaced and measured; the discrete states (in the paper's
    circuit, the phase monitor's latched phases, validity, crossing times and period) are not
    perturbed: each copy carries its own, so a copy whose crossing falls a step later latches it
    a step later, as its own trajectory does. The reference and the displaced copy are each a
    :class:`~neurobody.live.LiveRun`, advanced one renormalisation interval at a time (with
    ``stepping="fused"``, one call of the fused step per interval, so that long horizons are fast,
    however short the interval); per-system parameters of the circuit apply to both copies.

    Args:
        simulator: gives the circuit, the step ``dt`` and the stepping.
        state: the start ``[B]`` (e.g. ``circuit.initial_state(B)`` or ``run.state``).
        duration: the measured time (s) after the transient (whole intervals count).
        renorm_time: the time between renormalisations (s; e.g. one CPG period); a multiple of
            the step.
        d0: the separation kept in the continuous state.
        transient: time run first without measuring (s).
        t0: the time of ``state``.
        seed: the seed of the initial displacement's direction.

    Returns:
        ``[B]`` exponents in 1/s.
    """
    steps = int(round(renorm_time / simulator.dt))
    n_renorm = int(duration // renorm_time)
    if steps < 1 or n_renorm < 1:
        raise ValueError(f"need dt <= renorm_time <= duration, got {renorm_time=}, {duration=}")
    if not d0 > 0:
        raise ValueError(f"d0 must be > 0, got {d0}")
    ref = LiveRun(simulator, state, t0=t0)
    if transient > 0:
        ref.advance(simulator.steps_of(transient))
    # the continuous state is the flat yc [D, B]; the copy is displaced there, its discrete state its own
    y = ref.yc.t()
    gen = torch.Generator().manual_seed(seed)
    direction = torch.randn(y.shape, generator=gen, dtype=torch.float64).to(y)
    direction = direction / torch.linalg.vector_norm(direction, dim=1, keepdim=True)
    per = ref.copy()
    per.yc = (y + d0 * direction).t().contiguous()
    total = torch.zeros(y.shape[0], dtype=torch.float64, device=y.device)
    for _ in range(n_renorm):
        ref.advance(steps)
        per.advance(steps)
        growth, pulled = _renormalise(ref.yc.t(), per.yc.t(), d0)
        total = total + growth
        per.yc = pulled.t().contiguous()
    return total / (n_renorm * steps * simulator.dt)
