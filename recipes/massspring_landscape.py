"""The attractor landscape of the basic mass-spring system (section 4.2, Figures 3 and 4).

Figure 4: a grid of initial phases (phi_12, phi_13) with small random deviations, every run at
mu = 0 (z = 0.73) with the homosynaptic unit reflex weights and learning off; the Poincare points
are the phases of CPG 2 and 3 each time CPG 1 crosses its zero phase. Figure 3: the same
Poincare points, after a transient, for a sweep of fixed mu.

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
import math
import time
from pathlib import Path

import numpy as np
import torch

from bodies.massspring import massspring_circuit
from neurobody.analysis import cluster_points, density_map, last_points, phase_grid, torus_distance, wrap
from neurobody.architectures import PaperConfig
from neurobody.blocks.constants import PERIOD
from neurobody.plotting import plot_landscape, plot_poincare_vs_parameter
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
    p.add_argument("--printed", action="store_true", help="the model as printed (it does not work)")
    p.add_argument("--mu", type=str, default="0,0.2,0.4,0.6,0.8,0.9,0.95,0.97,0.99,1.0", help="Figure 3's mu values")
    p.add_argument("--fig3-runs", type=int, default=4, help="initial conditions per mu value")
    p.add_argument("--fig3-revolutions", type=float, default=80, help="Figure 3 run length in periods")
    p.add_argument("--every", type=int, default=50, help="sample the logs every this many steps")
    p.add_argument("--eager", action="store_true", help="do not compile the stepping (slower; no compile wait)")
    p.add_argument("--chunk", type=int, default=2, help="steps per compiled call (compile time grows with it)")
    p.add_argument("--threads", type=int, default=1, help="torch threads (more oversubscribe a busy machine)")
    p.add_argument("--no-progress", action="store_true")
    return p.parse_args(argv)


def _stepping(args) -> dict:
    return {
        "compile": False if args.eager else "cpp_wrapper",
        "chunk": args.chunk,
        "progress": not args.no_progress,
    }


def run_grid(args, config: PaperConfig, dt: float) -> dict:
    phases = phase_grid(args.grid, args.xi, args.seed)
    batch = phases.shape[0]
    circuit = massspring_circuit(config.with_(fixed_mu=0.0, learning=0.0), initial_phase=phases)
    sim = Simulator(circuit, dt, record=["phase.phi", "body.com_pos"], every=args.every, **_stepping(args))
    start = time.perf_counter()
    run = sim.run(circuit.initial_state(batch), args.revolutions * PERIOD, out_dir=args.out / "fig4_run")
    wall = time.perf_counter() - start
    ev = run.events["phase.phase"]
    last, spread = last_points(ev.batch, ev.values, batch, k=10)
    final = last[:, -1]
    converged = spread < 0.05
    clusters = cluster_points(final[converged], radius=0.3) if converged.any() else []
    drift = torus_distance(final, phases[:, 1:3])
    radius = torch.linalg.vector_norm(run.records["body", "com_pos"][:, -200:], dim=-1)
    plot_landscape(
        ev.values.numpy(),
        ev.batch.numpy(),
        final.numpy(),
        density_map(ev.values).numpy(),
        args.out / "fig4_landscape.png",
        marks=PAPER_MARKS,
        title=f"{'printed' if args.printed else 'working'} model, {args.grid}x{args.grid} grid, "
        f"{args.revolutions:g} revolutions, dt={dt:g}",
    )
    return {
        "grid": args.grid,
        "revolutions": args.revolutions,
        "systems": batch,
        "wall_s": wall,
        "system_steps_per_s": batch * run.steps / wall,
        "poincare_points": len(ev),
        "converged_runs": int(converged.sum()),
        "clusters": [{k: c[k] for k in ("center", "count")} for c in clusters],
        "in_phase_runs": int((torus_distance(final, torch.zeros(2, dtype=final.dtype)) < 0.3).sum()),
        "mean_phase_drift_rad": float(drift.nanmean()),
        "final_mass_radius_mean": float(radius.mean()),
        "final_mass_radius_max": float(radius.max()),
        "final_points": final.tolist(),
        "initial_points": phases[:, 1:3].tolist(),
    }


def run_mu_sweep(args, config: PaperConfig, dt: float) -> dict:
    mus = torch.tensor([float(m) for m in args.mu.split(",")], dtype=torch.float64)
    per = args.fig3_runs
    mu = mus.repeat_interleave(per)
    gen = torch.Generator().manual_seed(args.seed + 1)
    phases = torch.zeros(len(mu), 3, dtype=torch.float64)
    phases[:, 1:] = wrap(2 * math.pi * torch.rand(len(mu), 2, generator=gen, dtype=torch.float64))
    circuit = massspring_circuit(config.with_(fixed_mu=mu, learning=0.0), initial_phase=phases)
    sim = Simulator(circuit, dt, every=args.chunk * 10**6, **_stepping(args))
    duration = args.fig3_revolutions * PERIOD
    run = sim.run(circuit.initial_state(len(mu)), duration, out_dir=args.out / "fig3_run")
    ev = run.events["phase.phase"]
    keep = ev.time > duration / 2
    plot_poincare_vs_parameter(
        mu[ev.batch[keep]].numpy(),
        ev.values[keep].numpy(),
        args.out / "fig3_poincare_mu.png",
        title=f"Poincaré points after {args.fig3_revolutions / 2:g} periods, {per} runs per μ",
    )
    spread = {}
    for m in mus.tolist():
        sel = keep & (mu[ev.batch] == m)
        pts = ev.values[sel]
        # phase change per revolution: how much the phases wander at this mu
        steps = [
            torus_distance(pts[ev.batch[sel] == b][1:], pts[ev.batch[sel] == b][:-1]) for b in ev.batch[sel].unique()
        ]
        per_rev = torch.cat(steps) if steps else torch.zeros(0)
        spread[f"{m:g}"] = float(per_rev.mean()) if len(per_rev) else float("nan")
    return {"mu": mus.tolist(), "runs_per_mu": per, "revolutions": args.fig3_revolutions, "mean_phase_step_rad": spread}


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    if args.out.exists() and any(args.out.iterdir()):
        raise SystemExit(f"{args.out} exists and is not empty: choose a new --out")
    args.out.mkdir(parents=True, exist_ok=True)
    config = PaperConfig.printed() if args.printed else PaperConfig()
    dt = args.dt or config.dt
    summary = {
        "configuration": "printed" if args.printed else "working",
        "config": config.summary(),
        "dt": dt,
        "figure4": run_grid(args, config, dt),
        "figure3": run_mu_sweep(args, config, dt),
        "paper": {"attractors": [[-2.87, 1.09], [1.09, -2.87]], "saddle": [2.2, 2.2]},
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1, default=float))
    f4 = summary["figure4"]
    print(f"Figure 4: {f4['converged_runs']}/{f4['systems']} runs converged; clusters:")
    for c in f4["clusters"][:6]:
        print(f"  ({c['center'][0]:+.2f}, {c['center'][1]:+.2f})  {c['count']} runs")
    print(f"wrote {args.out}/fig4_landscape.png, fig3_poincare_mu.png, summary.json")
    return summary


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
