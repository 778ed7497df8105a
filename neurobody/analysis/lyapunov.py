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

import math
from collections.abc import Callable

import torch
from tensordict import TensorDict
from torch import Tensor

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
    tiny = torch.finfo(y.dtype).tiny
    for _ in range(n_renorm):
        for _ in range(renorm_every):
            y = step_fn(y)
        ref, per = y[:b], y[b:].clone()
        diff = per[:, mask] - ref[:, mask]
        d = torch.linalg.vector_norm(diff, dim=1).clamp_min(tiny)
        total = total + torch.log(d / d0)
        per[:, mask] = ref[:, mask] + diff * (d0 / d)[:, None]
        y = torch.cat([ref, per])
    return total / (n_renorm * renorm_every * dt)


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

    Every state port is flattened into one vector per system; only the continuous ports are
    displaced and measured. The discrete states (in the paper's circuit, the phase monitor's
    latched phases, validity, crossing times and period) are not perturbed: each copy carries
    its own through :meth:`~neurobody.simulator.Simulator.step_state` (which packs the state and
    calls :meth:`~neurobody.simulator.Simulator.step`), so a copy whose crossing falls a step
    later latches it a step later, as its own trajectory does. Time advances from ``t0`` with
    the simulator's step; the two copies run as one batch of ``2B`` unless the circuit has
    per-system parameters, in which case each half is stepped with them.

    Args:
        simulator: gives the circuit, the step ``dt`` and the integrator.
        state: the start ``[B]`` (e.g. ``circuit.initial_state(B)`` or ``run.state``).
        duration: the measured time (s) after the transient.
        renorm_time: the time between renormalisations (s; e.g. one CPG period).
        d0: the separation kept in the continuous state.
        transient: time run first without measuring (s).
        t0: the time of ``state``.
        seed: the seed of the initial displacement's direction.

    Returns:
        ``[B]`` exponents in 1/s.
    """
    circuit, dt = simulator.circuit, simulator.dt
    ports = [(name, p) for name, block in circuit.blocks.items() for p in block.state_ports]
    sizes = [math.prod(p.shape) for _, p in ports]
    b = int(state.batch_size[0])
    try:
        circuit.check_batch(2 * b)
        piece = None
    except ValueError:
        piece = b  # per-system parameters of batch B: step the reference and the copy apart

    def flatten(td: TensorDict, t: Tensor) -> Tensor:
        y = torch.cat([td[name, p.name].reshape(t.shape[0], -1) for name, p in ports], dim=1)
        return torch.cat([y, t.to(y)], dim=1)

    def step(y: Tensor) -> Tensor:
        parts = []
        for h in y.split(piece or y.shape[0]):
            *values, t = h.split([*sizes, 1], dim=1)
            nested: dict[str, dict[str, Tensor]] = {}
            for (name, p), v in zip(ports, values, strict=True):
                nested.setdefault(name, {})[p.name] = v.reshape(-1, *p.shape)
            td, _ = simulator.step_state(TensorDict(nested, batch_size=[h.shape[0]]), float(t[0, 0]))
            parts.append(flatten(td, t + dt))
        return torch.cat(parts)

    time = torch.full((b, 1), t0, dtype=torch.float64, device=state.device)
    mask = torch.tensor([not p.discrete for (_, p), n in zip(ports, sizes, strict=True) for _ in range(n)] + [False])
    return largest_lyapunov(
        step,
        flatten(state, time),
        dt,
        n_steps=int(round(duration / dt)),
        renorm_every=max(1, int(round(renorm_time / dt))),
        d0=d0,
        transient_steps=int(round(transient / dt)),
        perturbed=mask,
        seed=seed,
    )
