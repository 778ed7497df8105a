"""The attractor landscape of the basic mass-spring system (section 4.2, Figures 3 and 4).

Figure 4: a grid of initial phases (phi_12, phi_13) with small random deviations, every run at
mu = 0 (z = 0.73) with the homosynaptic unit reflex weights and learning off; the Poincare points
are the phases of CPG 2 and 3 each time CPG 1 crosses its zero phase. Figure 3: the same
Poincare points, after a transient, for a sweep of fixed mu, and (which the paper leaves out) the
largest Lyapunov exponent of each of those runs from where it ended, renormalised every period.

All runs of a figure are one batch. Writes to ``--out``: ``fig4_landscape.png``,
``fig3_poincare_mu.png``, the run folders (TensorDict logs, event logs, final state) and
``summary.json`` (where the runs ended, the clusters of end points, the drift of the phases).

The default configuration is the working one (muscles pre-stretched to twice their rest length,
negative Ib feedback into the SAM); ``--printed`` runs the model as printed, in which the mass
never moves and the CPGs stay uncoupled.

    python recipes/massspring_landscape.py                     # small default, a few minutes
    python recipes/massspring_landscape.py --grid 20 --revolutions 300   # the paper's Figure 4
"""

from __future__ import annotations

import argparse
import json
import shutil
import time
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

from bodies.massspring import massspring_circuit
from neurobody.analysis import (
    Landscape,
    lyapunov_of_circuit,
    phase_grid,
    phase_wander,
    random_phases,
    torus_distance,
)
from neurobody.architectures import PaperConfig
from neurobody.architectures.paper import PRESETS, with_settings
from neurobody.blocks.constants import PERIOD
from neurobody.blocks.motor import homosynaptic_weights
from neurobody.plotting import plot_landscape, plot_poincare_vs_parameter
from neurobody.recording import Run
from neurobody.simulator import Simulator

#: where the paper reports the basic landscape's features (section 4.2)
PAPER_MARKS = {"paper attractor": (-2.87, 1.09), "paper attractor ": (1.09, -2.87), "paper saddle": (2.2, 2.2)}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/massspring_landscape"), help="output folder (new)")
    p.add_argument("--grid", type=int, default=8, help="grid size per axis (the paper: 20)")
    p.add_argument("--revolutions", type=float, default=120, help="run length in CPG periods (the paper: > 300)")
    p.add_argument("--xi", type=float, default=0.01, help="std of the random deviation of each grid point (rad)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dt", type=float, default=None, help="step (s); default: the configuration's (0.01)")
    p.add_argument(
        "--preset",
        choices=tuple(PRESETS),
        default="exploring",
        help="the configuration (PaperConfig presets): exploring (default), working, printed",
    )
    p.add_argument("--printed", action="store_true", help="the same as --preset printed (it does not work)")
    p.add_argument(
        "--set", action="append", default=[], metavar="FIELD=JSON", help="set any PaperConfig field (repeatable)"
    )
    p.add_argument("--mu", type=str, default="0,0.2,0.4,0.6,0.8,0.9,0.95,0.97,0.99,1.0", help="Figure 3's mu values")
    p.add_argument("--fig3-runs", type=int, default=4, help="initial conditions per mu value")
    p.add_argument("--fig3-revolutions", type=float, default=80, help="Figure 3 run length in periods")
    p.add_argument(
        "--lyapunov-periods",
        type=float,
        default=100,
        help="periods over which the Lyapunov exponent of each Figure 3 run is measured (renormalised every period)",
    )
    p.add_argument("--every", type=int, default=50, help="sample the logs every this many steps")
    add_stepping_arguments(p)
    return p.parse_args(argv)


#: steps per call: a fused or looped chunk compiles one step whatever its length; an unrolled one
#: compiles every step of it (minutes at 4 steps)
LOOP_CHUNK, UNROLLED_CHUNK = 1000, 2


def add_stepping_arguments(p) -> None:
    """``--eager``, ``--unrolled``, ``--chunk``, ``--threads``, ``--no-progress`` (every recipe's)."""
    p.add_argument("--eager", action="store_true", help="do not compile the stepping (slower; no compile wait)")
    p.add_argument(
        "--unrolled",
        action="store_true",
        help="torch.compile unrolled chunks instead of the fused step (the engine's first stepper; slower)",
    )
    p.add_argument(
        "--chunk",
        type=int,
        help=f"steps per call (default {LOOP_CHUNK}; {UNROLLED_CHUNK} with --unrolled, whose compile grows with it)",
    )
    p.add_argument("--threads", type=int, default=1, help="torch threads (more oversubscribe a busy machine)")
    p.add_argument("--no-progress", action="store_true")


def stepping(args) -> dict:
    """The simulator options of :func:`add_stepping_arguments`: by default the fused step (the
    circuit's step as one C++ loop over systems and steps, compiled in seconds)."""
    loop = not args.unrolled
    return {
        "compile": False if args.eager else ("fused" if loop else "cpp_wrapper"),
        "loop": loop,
        "chunk": args.chunk or (LOOP_CHUNK if loop else UNROLLED_CHUNK),
        "progress": not args.no_progress,
    }


def new_out_folder(out: Path, resume: bool = False, hint: str = "") -> None:
    """Create a recipe's output folder; one that already holds files is refused (``hint`` is
    added to the message) unless ``resume``."""
    if out.exists() and any(out.iterdir()) and not resume:
        raise SystemExit(f"{out} exists and is not empty: choose a new --out{hint}")
    out.mkdir(parents=True, exist_ok=True)


def complete_run(folder: Path, steps: int, label: str) -> Run | None:
    """The run saved in ``folder`` if it completed all ``steps`` steps and its meta carries
    ``label`` (what it ran, e.g. a sweep batch's configurations), so that a resumed recipe can
    reuse it; else ``None``, and an incomplete or different run there is removed, to be run
    again."""
    meta = folder / "meta.json"
    if meta.exists():
        saved = json.loads(meta.read_text())
        if saved.get("complete") and saved.get("steps") == steps and saved.get("label") == label:
            return Run.load(folder)
    if folder.exists():
        shutil.rmtree(folder)
    return None


def mass_radius(run: Run, periods: float = 10.0) -> Tensor:
    """The mass's distance from the centre at the samples of the last ``periods`` CPG periods of
    ``run`` (which records ``body.com_pos``) ``[B, T']``."""
    late = run.records["time"][0] >= run.t - periods * PERIOD
    return torch.linalg.vector_norm(run.records["body", "com_pos"][:, late], dim=-1)


def describe_landscape(land: Landscape, radius: Tensor) -> dict:
    """Figure 4's numbers for a landscape and its runs' late mass radii ``[G, T']``: where the
    runs ended, the clusters of the converged end points, how many ended near the in-phase point
    (0, 0), whether the run started nearest to it stayed there (it is stable if so; with an odd
    grid that run starts at (0, 0) up to the grid's deviation; ``None`` when no run starts within
    0.1 rad of it, as with an even grid), the drift of the phases."""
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


def run_grid(args, config: PaperConfig, dt: float) -> dict:
    phases = phase_grid(args.grid, args.xi, args.seed)
    batch = phases.shape[0]
    circuit = massspring_circuit(config.with_(fixed_mu=0.0, learning=0.0), initial_phase=phases)
    sim = Simulator(circuit, dt, record=["phase.phi", "body.com_pos"], every=args.every, **stepping(args))
    start = time.perf_counter()
    duration = args.revolutions * PERIOD
    run = sim.run(circuit.initial_state(batch), duration, out_dir=args.out / "fig4_run")
    wall = time.perf_counter() - start
    land = Landscape.from_events(run.events["phase.phase"], phases[:, 1:3], homosynaptic_weights(3), duration)
    plot_grid_landscape(
        land,
        args.out / "fig4_landscape.png",
        f"{'printed' if args.printed else args.preset} configuration ({config.departure_note()}),\n"
        f"{args.grid}x{args.grid} grid, "
        f"{args.revolutions:g} revolutions, dt={dt:g}",
    )
    return {
        "grid": args.grid,
        "revolutions": args.revolutions,
        "wall_s": wall,
        "system_steps_per_s": batch * run.steps / wall,
        "poincare_points": len(land.points),
        **describe_landscape(land, mass_radius(run)),
    }


def run_mu_sweep(args, config: PaperConfig, dt: float) -> dict:
    mus = torch.tensor([float(m) for m in args.mu.split(",")], dtype=torch.float64)
    per = args.fig3_runs
    mu = mus.repeat_interleave(per)
    phases = random_phases(len(mu), args.seed + 1)
    circuit = massspring_circuit(config.with_(fixed_mu=mu, learning=0.0), initial_phase=phases)
    sim = Simulator(circuit, dt, every=10**9, **stepping(args))
    duration = args.fig3_revolutions * PERIOD
    run = sim.run(circuit.initial_state(len(mu)), duration, out_dir=args.out / "fig3_run")
    ev = run.events["phase.phase"]
    keep = ev.time > duration / 2
    # the largest Lyapunov exponent of each run, from where the Figure 3 run ended
    start = time.perf_counter()
    lam = lyapunov_of_circuit(sim, run.state, args.lyapunov_periods * PERIOD, PERIOD, t0=run.t, seed=args.seed)
    lyapunov_wall = time.perf_counter() - start
    plot_poincare_vs_parameter(
        mu[ev.batch[keep]].numpy(),
        ev.values[keep].numpy(),
        args.out / "fig3_poincare_mu.png",
        title=f"{config.departure_note()}\n"
        f"Poincaré points after {args.fig3_revolutions / 2:g} periods, {per} runs per μ;"
        f" Lyapunov exponents over the next {args.lyapunov_periods:g} periods",
        lyapunov=(mu.numpy(), lam.numpy()),
    )
    # how much the phases wander at each mu: the phase change per revolution, the torus cells visited
    step, cells = phase_wander(ev.batch, ev.time, ev.values, len(mu), after=duration / 2)
    return {
        "mu": mus.tolist(),
        "runs_per_mu": per,
        "revolutions": args.fig3_revolutions,
        "mean_phase_step_rad": {f"{m:g}": float(step[mu == m].nanmean()) for m in mus.tolist()},
        "cells_visited_fraction": {f"{m:g}": float(cells[mu == m].mean()) for m in mus.tolist()},
        "lyapunov_periods": args.lyapunov_periods,
        "lyapunov_wall_s": lyapunov_wall,
        "lyapunov_per_s": {f"{m:g}": lam[mu == m].tolist() for m in mus.tolist()},
    }


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    new_out_folder(args.out)
    name = "printed" if args.printed else args.preset
    config = with_settings(PRESETS[name](), args.set)
    dt = args.dt or config.dt
    summary = {
        "configuration": name,
        "config": config.summary(),
        "departures": config.departures(),
        "dt": dt,
        "seed": args.seed,
        "figure4": run_grid(args, config, dt),
        "figure3": run_mu_sweep(args, config, dt),
        "paper": {"attractors": [[-2.87, 1.09], [1.09, -2.87]], "saddle": [2.2, 2.2]},
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    f4 = summary["figure4"]
    print(f"Figure 4: {f4['converged_runs']}/{f4['systems']} runs converged; clusters:")
    for c in f4["clusters"][:6]:
        print(f"  ({c['center'][0]:+.2f}, {c['center'][1]:+.2f})  {c['count']} runs")
    f3 = summary["figure3"]
    print("Figure 3: mu, mean phase step per revolution (rad), largest Lyapunov exponents (1/s):")
    for m, step in f3["mean_phase_step_rad"].items():
        print(f"  {m:>5}  {step:6.3f}  " + " ".join(f"{v:+.4f}" for v in f3["lyapunov_per_s"][m]))
    print(f"wrote {args.out}/fig4_landscape.png, fig3_poincare_mu.png, summary.json")
    return summary


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
