"""The attractor landscape of the basic mass-spring system (section 4.2, Figures 3 and 4).

Figure 4: a grid of initial phases (phi_12, phi_13) with small random deviations, every run at
mu = 0 (z = 0.73) with the homosynaptic unit reflex weights and learning off; the Poincare points
are the phases of CPG 2 and 3 each time CPG 1 crosses its zero phase. Figure 3: the same
Poincare points, after a transient, for a sweep of fixed mu, and (which the paper leaves out) the
largest Lyapunov exponent of each of those runs from where it ended, renormalised every period.
All runs of a figure are one batch.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from ..analysis import (
    Landscape,
    lyapunov_of_circuit,
    phase_grid,
    phase_wander,
    random_phases,
    torus_distance,
)
from ..analysis.plotting import plot_landscape, plot_poincare_vs_parameter
from ..architectures import PaperConfig
from ..blocks.constants import PERIOD
from ..blocks.motor import homosynaptic_weights
from ..recording import Run
from ..simulator import Simulator
from .massspring import massspring_circuit
from .results import ConfigurationResult, Result, unsaved
from .runs import DEFAULT_STEPPING, Stepping

__all__ = [
    "PAPER_MARKS",
    "GridLandscape",
    "LandscapeDescription",
    "LandscapeSettings",
    "LandscapeStudy",
    "MuSweep",
    "describe_landscape",
    "landscape_lines",
    "landscape_study",
    "mass_radius",
    "plot_figure3",
    "plot_figure4",
    "plot_grid_landscape",
]

#: where the paper reports the basic landscape's features (section 4.2)
PAPER_MARKS = {"paper attractor": (-2.87, 1.09), "paper attractor ": (1.09, -2.87), "paper saddle": (2.2, 2.2)}
PAPER_FEATURES = {"attractors": [[-2.87, 1.09], [1.09, -2.87]], "saddle": [2.2, 2.2]}


@dataclass(frozen=True)
class LandscapeSettings:
    """The sizes of the landscape study.

    Attributes:
        grid: Figure 4's grid points per axis (the paper: 20).
        revolutions: Figure 4's run length in CPG periods (the paper: > 300).
        xi: std of the random deviation of each grid point (rad).
        seed: seed of the grid's deviations, Figure 3's initial phases and the Lyapunov perturbation.
        every: sample the Figure 4 logs every this many steps.
        mu: Figure 3's fixed mu values.
        fig3_runs: initial conditions per mu value.
        fig3_revolutions: Figure 3's run length in periods.
        lyapunov_periods: periods over which the Lyapunov exponent of each Figure 3 run is measured.
    """

    grid: int = 8
    revolutions: float = 120
    xi: float = 0.01
    seed: int = 0
    every: int = 50
    mu: tuple[float, ...] = (0.0, 0.2, 0.4, 0.6, 0.8, 0.9, 0.95, 0.97, 0.99, 1.0)
    fig3_runs: int = 4
    fig3_revolutions: float = 80
    lyapunov_periods: float = 100

    def __post_init__(self) -> None:
        if self.grid < 1 or self.fig3_runs < 1 or self.every < 1:
            raise ValueError("LandscapeSettings: grid, fig3_runs and every must be >= 1")
        if not self.mu:
            raise ValueError("LandscapeSettings: mu needs at least one value")


@dataclass
class LandscapeDescription(Result):
    """Figure 4's numbers for one landscape (:func:`describe_landscape`)."""

    systems: int
    converged_runs: int
    clusters: list[dict[str, Any]]
    in_phase_runs: int
    in_phase_start: list[float]
    in_phase_stable: bool | None
    mean_phase_drift_rad: float
    final_mass_radius_mean: float
    final_mass_radius_max: float
    final_points: list[list[float]]
    initial_points: list[list[float]]


@dataclass(kw_only=True)
class GridLandscape(LandscapeDescription):
    """Figure 4: the grid's landscape, its size and its speed; ``landscape`` (not saved) the
    :class:`~neurobody.analysis.Landscape` its figure draws."""

    grid: int
    revolutions: float
    wall_s: float
    system_steps_per_s: float
    poincare_points: int
    landscape: Landscape | None = unsaved()


@dataclass
class MuSweep(Result):
    """Figure 3: per fixed mu value, the phase change per revolution, the torus cells visited and
    the largest Lyapunov exponents (1/s). ``poincare`` and ``lyapunov`` (not saved) are the
    figure's data: ``(mu per point, points)`` and ``(mu per run, exponents)``."""

    mu: list[float]
    runs_per_mu: int
    revolutions: float
    mean_phase_step_rad: dict[str, float]
    cells_visited_fraction: dict[str, float]
    lyapunov_periods: float
    lyapunov_wall_s: float
    lyapunov_per_s: dict[str, list[float]]
    poincare: tuple[np.ndarray, np.ndarray] | None = unsaved()
    lyapunov: tuple[np.ndarray, np.ndarray] | None = unsaved()


@dataclass
class LandscapeStudy(ConfigurationResult):
    """The landscape study's result (``summary.json`` of ``recipes/massspring_landscape.py``);
    ``note`` (not saved) the configuration's departures from the printed model, for the titles."""

    dt: float
    seed: int
    figure4: GridLandscape
    figure3: MuSweep
    paper: dict[str, Any]
    note: str | None = unsaved()


def mass_radius(run: Run, periods: float = 10.0) -> Tensor:
    """The mass's distance from the centre at the samples of the last ``periods`` CPG periods of
    ``run`` (which records ``body.com_pos``) ``[B, T']``."""
    late = run.records["time"][0] >= run.t - periods * PERIOD
    return torch.linalg.vector_norm(run.records["body", "com_pos"][:, late], dim=-1)


def describe_landscape(land: Landscape, radius: Tensor) -> dict[str, Any]:
    """Figure 4's numbers (the fields of :class:`LandscapeDescription`) for a landscape and its
    runs' late mass radii ``[G, T']``: where the runs ended, the clusters of the converged end
    points, how many ended near the in-phase point (0, 0), whether the run started nearest to it
    stayed there (it is stable if so; with an odd grid that run starts at (0, 0) up to the grid's
    deviation; ``None`` when no run starts within 0.1 rad of it, as with an even grid), the drift
    of the phases."""
    converged = land.converged()
    near = land.ended_near()
    distance = torus_distance(land.initial, torch.zeros(2, dtype=land.initial.dtype))
    start = int(distance.argmin())
    return {
        "systems": len(land.initial),
        "converged_runs": int(converged.sum()),
        "clusters": land.attractors(),
        "in_phase_runs": int(near.sum()),
        "in_phase_start": land.initial[start].tolist(),
        "in_phase_stable": bool(near[start] and converged[start]) if distance[start] < 0.1 else None,
        "mean_phase_drift_rad": float(land.drift().nanmean()),
        "final_mass_radius_mean": float(radius.mean()),
        "final_mass_radius_max": float(radius.max()),
        "final_points": land.final.tolist(),
        "initial_points": land.initial.tolist(),
    }


def figure4(
    config: PaperConfig, dt: float, settings: LandscapeSettings, stepping: Stepping, out: Path
) -> GridLandscape:
    """Figure 4's grid at mu = 0 with learning off, one batch; its run is saved in ``out``."""
    s = settings
    phases = phase_grid(s.grid, s.xi, s.seed)
    batch = phases.shape[0]
    circuit = massspring_circuit(config.with_(fixed_mu=0.0, learning=0.0), initial_phase=phases)
    sim = Simulator(circuit, dt, record=["phase.phi", "body.com_pos"], every=s.every, **stepping.options())
    start = time.perf_counter()
    duration = s.revolutions * PERIOD
    run = sim.run(circuit.initial_state(batch), duration, out_dir=out)
    wall = time.perf_counter() - start
    land = Landscape.from_events(run.events["phase.phase"], phases[:, 1:3], homosynaptic_weights(3), duration)
    return GridLandscape(
        **describe_landscape(land, mass_radius(run)),
        grid=s.grid,
        revolutions=s.revolutions,
        wall_s=wall,
        system_steps_per_s=batch * run.steps / wall,
        poincare_points=len(land.points),
        landscape=land,
    )


def figure3(config: PaperConfig, dt: float, settings: LandscapeSettings, stepping: Stepping, out: Path) -> MuSweep:
    """Figure 3's runs at fixed mu (one batch, saved in ``out``) and the largest Lyapunov
    exponent of each from where it ended."""
    s = settings
    mus = torch.tensor([float(m) for m in s.mu], dtype=torch.float64)
    mu = mus.repeat_interleave(s.fig3_runs)
    phases = random_phases(len(mu), s.seed + 1)
    circuit = massspring_circuit(config.with_(fixed_mu=mu, learning=0.0), initial_phase=phases)
    sim = Simulator(circuit, dt, every=10**9, **stepping.options())
    duration = s.fig3_revolutions * PERIOD
    run = sim.run(circuit.initial_state(len(mu)), duration, out_dir=out)
    ev = run.events["phase.phase"]
    keep = ev.time > duration / 2
    start = time.perf_counter()
    lam = lyapunov_of_circuit(sim, run.state, s.lyapunov_periods * PERIOD, PERIOD, t0=run.t, seed=s.seed)
    lyapunov_wall = time.perf_counter() - start
    # how much the phases wander at each mu: the phase change per revolution, the torus cells visited
    step, cells = phase_wander(ev.batch, ev.time, ev.values, len(mu), after=duration / 2)
    return MuSweep(
        mu=mus.tolist(),
        runs_per_mu=s.fig3_runs,
        revolutions=s.fig3_revolutions,
        mean_phase_step_rad={f"{m:g}": float(step[mu == m].nanmean()) for m in mus.tolist()},
        cells_visited_fraction={f"{m:g}": float(cells[mu == m].mean()) for m in mus.tolist()},
        lyapunov_periods=s.lyapunov_periods,
        lyapunov_wall_s=lyapunov_wall,
        lyapunov_per_s={f"{m:g}": lam[mu == m].tolist() for m in mus.tolist()},
        poincare=(mu[ev.batch[keep]].numpy(), ev.values[keep].numpy()),
        lyapunov=(mu.numpy(), lam.numpy()),
    )


def landscape_study(
    config: PaperConfig,
    out: Path,
    settings: LandscapeSettings = LandscapeSettings(),
    stepping: Stepping = DEFAULT_STEPPING,
    dt: float | None = None,
    configuration: str = "working",
) -> LandscapeStudy:
    """Figures 4 and 3 of ``config`` at step ``dt`` (default ``config.dt``); the runs are saved in
    ``out / "fig4_run"`` and ``out / "fig3_run"``. ``configuration`` names ``config`` in the result."""
    dt = dt or config.dt
    return LandscapeStudy(
        configuration=configuration,
        config=config.summary(),
        departures=config.departures(),
        dt=dt,
        seed=settings.seed,
        figure4=figure4(config, dt, settings, stepping, Path(out) / "fig4_run"),
        figure3=figure3(config, dt, settings, stepping, Path(out) / "fig3_run"),
        paper=PAPER_FEATURES,
        note=config.departure_note(),
    )


def plot_grid_landscape(land: Landscape, path: Path, title: str) -> None:
    """Figure 4 of one landscape, with the paper's attractors and saddle marked."""
    plot_landscape(
        land.points.numpy(),
        land.system.numpy(),
        land.final.numpy(),
        land.density().numpy(),
        path,
        marks=PAPER_MARKS,
        title=title,
    )


def _in_memory(data, what: str):
    if data is None:
        raise ValueError(f"{what} is not saved: plot a result computed in this process, not a loaded one")
    return data


def plot_figure4(study: LandscapeStudy, path: Path) -> None:
    """Figure 4 of a :func:`landscape_study`."""
    f4 = study.figure4
    title = (
        f"{study.configuration} configuration ({study.note or ''}),\n"
        f"{f4.grid}x{f4.grid} grid, {f4.revolutions:g} revolutions, dt={study.dt:g}"
    )
    plot_grid_landscape(_in_memory(f4.landscape, "figure4.landscape"), path, title)


def plot_figure3(study: LandscapeStudy, path: Path) -> None:
    """Figure 3 of a :func:`landscape_study`: Poincare points and Lyapunov exponents against mu."""
    f3 = study.figure3
    mu, points = _in_memory(f3.poincare, "figure3.poincare")
    plot_poincare_vs_parameter(
        mu,
        points,
        path,
        title=f"{study.note or ''}\n"
        f"Poincaré points after {f3.revolutions / 2:g} periods, {f3.runs_per_mu} runs per μ;"
        f" Lyapunov exponents over the next {f3.lyapunov_periods:g} periods",
        lyapunov=_in_memory(f3.lyapunov, "figure3.lyapunov"),
    )


def landscape_lines(study: LandscapeStudy) -> list[str]:
    """What a landscape study found, as lines to print: Figure 4's converged runs and first
    clusters; per mu of Figure 3, the mean phase step per revolution and the Lyapunov exponents."""
    f4, f3 = study.figure4, study.figure3
    lines = [f"Figure 4: {f4.converged_runs}/{f4.systems} runs converged; clusters:"]
    lines += [f"  ({c['center'][0]:+.2f}, {c['center'][1]:+.2f})  {c['count']} runs" for c in f4.clusters[:6]]
    lines.append("Figure 3: mu, mean phase step per revolution (rad), largest Lyapunov exponents (1/s):")
    for m, step in f3.mean_phase_step_rad.items():
        lines.append(f"  {m:>5}  {step:6.3f}  " + " ".join(f"{v:+.4f}" for v in f3.lyapunov_per_s[m]))
    return lines
