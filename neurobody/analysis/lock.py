"""Lock analysis: can performance-driven bifurcation (eqs 8-10) ever leave a stable pattern?

Eqs (9)-(10) admit a stationary state at any pattern that is stable at ``mu = 0``: with ``E``
steady, eq (10) relaxes ``E_d`` onto ``E``, so ``mu -> G(1) < epsilon`` and the system stays.
It leaves a pattern only if, while it sits there, ``mu`` rises to ``mu_c``, the smallest ``mu``
at which the pattern loses stability (Figure 3), i.e. if ``E / E_d`` falls below
``G^-1(mu_c)``: with ``E`` at the pattern's performance ``P``, the desired performance must
exceed ``E_d* = P / G^-1(mu_c)``. A basic system whose ``E_d`` stays below ``E_d*`` at every
pattern it reaches locks there for good.

:func:`lock_table` turns measurements (the pattern, its ``P``, the wander of runs held at a
ladder of fixed ``mu`` started on it) into these numbers; :func:`lock_analysis` runs the
measurements for any circuit builder and configuration.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

import torch
from torch import Tensor

from ..blocks.constants import PERIOD
from ..blocks.motor import homosynaptic_weights
from ..blocks.performance import landscape
from ..circuit import Circuit
from ..simulator import Simulator
from .landscape_learning import Landscape
from .lyapunov import lyapunov_of_circuit
from .phase_space import phase_grid, phase_wander, wrap

__all__ = ["NoWavesError", "WaveLock", "g_inverse", "destabilising_mu", "lock_table", "lock_analysis", "find_waves"]

#: A run held at fixed mu has left its pattern when its phases move this much per revolution (rad).
LEFT_STEP = 0.1


class NoWavesError(RuntimeError):
    """A landscape with fewer converged patterns than asked for (e.g. the printed model, where
    nothing moves)."""


def g_inverse(mu: Tensor | float, steepness: float = 16.0) -> Tensor:
    """The ratio ``x = E / E_d`` at which eq (9)'s ``G(x) = 1 / (1 + e^(k x - k/2))`` equals ``mu``
    (``0 < mu < 1``): ``x = 1/2 + ln(1/mu - 1) / k``."""
    mu = torch.as_tensor(mu, dtype=torch.float64)
    if bool(((mu <= 0) | (mu >= 1)).any()):
        raise ValueError(f"G's inverse needs 0 < mu < 1, got {mu.tolist()}")
    return 0.5 + torch.log(1.0 / mu - 1.0) / steepness


def destabilising_mu(mus: Sequence[float], left: Sequence[bool]) -> float:
    """The smallest ``mu`` of an increasing ladder from which on the pattern is left at every
    larger ``mu`` of the ladder (``nan`` if it holds at the top)."""
    if list(mus) != sorted(mus):
        raise ValueError(f"the mu ladder must increase, got {list(mus)}")
    mu_c = math.nan
    for mu, gone in zip(reversed(list(mus)), reversed(list(left)), strict=True):
        if not gone:
            break
        mu_c = mu
    return mu_c


@dataclass(frozen=True)
class WaveLock:
    """What it takes to leave one stable pattern.

    Attributes:
        wave: the pattern ``(phi_12, phi_13)`` (rad).
        performance: ``P`` of eq (20) there (the ``E`` a system sitting there settles at).
        mu: the ladder of fixed ``mu`` it was held at.
        step: the mean phase change per revolution at each ``mu`` (rad; the largest of the runs).
        lyapunov: the largest Lyapunov exponent at each ``mu`` (1/s; the largest of the runs), or
            empty when not measured.
        mu_c: the smallest ``mu`` from which on the pattern is left (:func:`destabilising_mu`;
            ``nan``: stable over the whole ladder).
        ratio_c: ``G^-1(mu_c)``: ``E / E_d`` must fall below this to leave.
        ed_needed: ``P / ratio_c``: the ``E_d`` above which a system on the pattern leaves it
            (``inf`` when it never does).
    """

    wave: tuple[float, float]
    performance: float
    mu: tuple[float, ...]
    step: tuple[float, ...]
    lyapunov: tuple[float, ...]
    mu_c: float
    ratio_c: float
    ed_needed: float

    def to_json(self) -> dict:
        return asdict(self)


def lock_table(
    waves: Tensor,
    performance: Tensor,
    mus: Sequence[float],
    step: Tensor,
    lyapunov: Tensor | None = None,
    left_step: float = LEFT_STEP,
    steepness: float = 16.0,
) -> list[WaveLock]:
    """The lock numbers of each pattern from measurements.

    Args:
        waves: the patterns ``[W, 2]``.
        performance: ``P`` at each ``[W]``.
        mus: the increasing ladder of fixed ``mu`` ``[M]``.
        step: the phase change per revolution of the runs held at each ``mu`` from each pattern
            ``[W, M, R]`` (``R`` runs each; NaN counts as not moving).
        lyapunov: their largest Lyapunov exponents ``[W, M, R]`` (1/s), optional: where given, a
            pattern is also left at a ``mu`` where any run's exponent exceeds ``0.01 / PERIOD``.
        left_step: the phase change per revolution that counts as leaving (rad).
        steepness: ``k`` of eq (9)'s ``G``.
    """
    mus = [float(m) for m in mus]
    step = torch.nan_to_num(step, nan=0.0)
    worst = step.amax(dim=-1)
    left = worst > left_step
    lam = None
    if lyapunov is not None:
        lam = lyapunov.amax(dim=-1)
        left = left | (lam > 0.01 / PERIOD)
    rows = []
    for w in range(len(waves)):
        mu_c = destabilising_mu(mus, left[w].tolist())
        ratio = float(g_inverse(mu_c, steepness)) if math.isfinite(mu_c) and mu_c < 1 else math.nan
        p = float(performance[w])
        rows.append(
            WaveLock(
                wave=(float(waves[w, 0]), float(waves[w, 1])),
                performance=p,
                mu=tuple(mus),
                step=tuple(worst[w].tolist()),
                lyapunov=() if lam is None else tuple(lam[w].tolist()),
                mu_c=mu_c,
                ratio_c=ratio,
                ed_needed=p / ratio if ratio > 0 else math.inf,
            )
        )
    return rows


CircuitBuilder = Callable[..., Circuit]


def find_waves(
    build: CircuitBuilder,
    config,
    grid: int = 4,
    revolutions: float = 80.0,
    count: int = 2,
    simulator: dict | None = None,
) -> Tensor:
    """The ``count`` patterns most runs of a ``grid`` x ``grid`` landscape at ``mu = 0`` converge
    to (Figure 4's procedure; the paper's circuit: its two rotating waves) ``[count, 2]``."""
    phases = phase_grid(grid)
    circuit = build(config.with_(fixed_mu=0.0, learning=0.0), initial_phase=phases)
    sim = Simulator(circuit, config.dt, every=10**9, **(simulator or {}))
    duration = revolutions * config.period
    run = sim.run(circuit.initial_state(len(phases)), duration, progress=False)
    land = Landscape.from_events(run.events["phase.phase"], phases[:, 1:3], homosynaptic_weights(3), duration)
    found = land.attractors()
    if len(found) < count:
        raise NoWavesError(f"only {len(found)} converged patterns in a {grid}x{grid} landscape; need {count}")
    return torch.tensor([c["center"] for c in found[:count]], dtype=torch.float64)


def lock_analysis(
    build: CircuitBuilder,
    config,
    mus: Sequence[float] = (0.8, 0.9, 0.94, 0.96, 0.98, 0.99, 1.0),
    waves: Tensor | None = None,
    runs: int = 2,
    revolutions: float = 60.0,
    lyapunov_periods: float = 0.0,
    xi: float = 0.05,
    seed: int = 0,
    simulator: dict | None = None,
) -> list[WaveLock]:
    """Measure :func:`lock_table` for a configuration of the paper's circuit.

    Every pattern is held at every ``mu`` of the ladder (``config.fixed_mu``, learning off, the
    homosynaptic weights), ``runs`` times from the pattern moved by a Gaussian deviation of
    ``xi`` rad, all in one batch, for ``revolutions`` CPG periods; the phase change per
    revolution is taken over the second half. With ``lyapunov_periods`` > 0 the largest
    Lyapunov exponent is measured after that, over that many periods.

    Args:
        build: the circuit builder (e.g. ``massspring_circuit``): ``build(config, initial_phase=)``.
        config: a :class:`~neurobody.architectures.PaperConfig` (its map gives ``P``).
        mus: the increasing ladder of fixed ``mu``.
        waves: the patterns ``[W, 2]``; by default :func:`find_waves` (a 4 x 4 landscape of
            ``revolutions`` periods).
        simulator: more :class:`~neurobody.simulator.Simulator` options (e.g. compiled stepping).
    """
    sim_opts = dict(simulator or {})
    sim_opts.setdefault("progress", False)
    if waves is None:
        waves = find_waves(build, config, revolutions=revolutions, simulator=sim_opts)
    waves = torch.as_tensor(waves, dtype=torch.float64).reshape(-1, 2)
    n_w, n_m = len(waves), len(mus)
    gen = torch.Generator().manual_seed(seed)
    start = waves.repeat_interleave(n_m * runs, dim=0)
    start = wrap(start + xi * torch.randn(start.shape, generator=gen, dtype=torch.float64))
    phases = torch.cat([torch.zeros(len(start), 1, dtype=torch.float64), start], dim=1)
    mu = torch.tensor(list(mus), dtype=torch.float64).repeat_interleave(runs).repeat(n_w)
    circuit = build(config.with_(fixed_mu=mu, learning=0.0), initial_phase=phases)
    sim = Simulator(circuit, config.dt, every=10**9, **sim_opts)
    duration = revolutions * config.period
    run = sim.run(circuit.initial_state(len(mu)), duration)
    ev = run.events["phase.phase"]
    step, _ = phase_wander(ev.batch, ev.time, ev.values, len(mu), after=duration / 2)
    lam = None
    if lyapunov_periods > 0:
        lam = lyapunov_of_circuit(sim, run.state, lyapunov_periods * config.period, config.period, t0=run.t)
        lam = lam.reshape(n_w, n_m, runs)
    centers = torch.as_tensor(config.centers, dtype=torch.float64)
    heights = torch.as_tensor(config.heights, dtype=torch.float64)
    p = landscape(waves, centers, heights, float(config.variance))
    return lock_table(waves, p, mus, step.reshape(n_w, n_m, runs), lam)


def hills_away_from_waves(
    centers: Tensor, heights: Tensor, variance: float, waves: Tensor, score: float = 0.03
) -> Tensor:
    """The paper's design rule for the map applied to a model's own stable patterns: "the
    performance map is designed such that the stable patterns do not have high performance"
    (section 4.3). Each hill (eq 20's Gaussian ``i``) whose own contribution at its nearest
    pattern exceeds ``score`` is moved straight away from that pattern, along the torus's
    shortest path, to the distance ``sqrt(2 sigma^2 ln(m_i / score))`` at which it contributes
    ``score``; the other hills stay.

    Args:
        centers: the hills' centres ``[K, 2]``; heights ``[K]``; variance ``sigma^2``.
        waves: the stable patterns ``[W, 2]`` (e.g. :func:`find_waves`).
        score: what a moved hill contributes at its nearest pattern.

    Returns:
        The new centres ``[K, 2]``, wrapped to ``[-pi, pi)``.
    """
    if not score > 0:
        raise ValueError(f"score must be > 0, got {score}")
    centers = torch.as_tensor(centers, dtype=torch.float64)
    heights = torch.as_tensor(heights, dtype=torch.float64)
    waves = torch.as_tensor(waves, dtype=torch.float64).reshape(-1, 2)
    out = centers.clone()
    for i in range(len(centers)):
        diff = wrap(centers[i] - waves)  # shortest displacement from each wave
        dist = diff.norm(dim=-1)
        w = int(dist.argmin())
        if heights[i] * torch.exp(-(dist[w] ** 2) / (2 * variance)) <= score:
            continue
        far = math.sqrt(2 * variance * math.log(float(heights[i]) / score))
        out[i] = wrap(waves[w] + diff[w] / dist[w] * far)
    return out
