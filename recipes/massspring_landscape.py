"""The attractor landscape of the basic mass-spring system (section 4.2, Figures 3 and 4).

Figure 4: a grid of initial phases (phi_12, phi_13) with small random deviations, every run at
mu = 0 (z = 0.73) with the homosynaptic unit reflex weights and learning off; the Poincare points
are the phases of CPG 2 and 3 each time CPG 1 crosses its zero phase. Figure 3: the same
Poincare points, after a transient, for a sweep of fixed mu, and (which the paper leaves out) the
largest Lyapunov exponent of each of those runs from where it ended, renormalised every period
(:mod:`neurobody.experiments.landscape`).

All runs of a figure are one batch. Writes to ``--out``: ``fig4_landscape.png``,
``fig3_poincare_mu.png``, the run folders (TensorDict logs, event logs, final state) and
``summary.json`` (where the runs ended, the clusters of end points, the drift of the phases).

The default configuration is the mass-spring recipes' (``authors_aspiration``: every printed value
with the authors' aspiration, which at a fixed mu has no part, so that its landscape is the working
configuration's; its readings are named in the summary and the figure titles); ``--preset
exploring`` has the couplings and the map of the screened departures; ``--printed`` runs the model
as printed, in which the mass never moves and the CPGs stay uncoupled.

    python recipes/massspring_landscape.py                     # small default, a few minutes
    python recipes/massspring_landscape.py --grid 20 --revolutions 300   # the paper's Figure 4
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from neurobody.architectures.paper import PRESETS, with_settings
from neurobody.experiments.cli import add_stepping_arguments, stepping_of
from neurobody.experiments.exploration import DEFAULT_PRESET
from neurobody.experiments.landscape import (
    LandscapeSettings,
    LandscapeStudy,
    landscape_study,
    plot_figure3,
    plot_figure4,
)
from neurobody.experiments.runs import new_out_folder

DEFAULT = LandscapeSettings()


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    d = DEFAULT
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/massspring_landscape"), help="output folder (new)")
    p.add_argument("--grid", type=int, default=d.grid, help="grid size per axis (the paper: 20)")
    p.add_argument("--revolutions", type=float, default=d.revolutions, help="run length in CPG periods (paper: > 300)")
    p.add_argument("--xi", type=float, default=d.xi, help="std of the random deviation of each grid point (rad)")
    p.add_argument("--seed", type=int, default=d.seed)
    p.add_argument("--dt", type=float, default=None, help="step (s); default: the configuration's (0.01)")
    p.add_argument(
        "--preset",
        choices=tuple(PRESETS),
        default=DEFAULT_PRESET,
        help=f"the configuration (PaperConfig presets; default {DEFAULT_PRESET})",
    )
    p.add_argument("--printed", action="store_true", help="the same as --preset printed (it does not work)")
    p.add_argument(
        "--set", action="append", default=[], metavar="FIELD=JSON", help="set any PaperConfig field (repeatable)"
    )
    p.add_argument("--mu", type=str, default=",".join(f"{m:g}" for m in d.mu), help="Figure 3's mu values")
    p.add_argument("--fig3-runs", type=int, default=d.fig3_runs, help="initial conditions per mu value")
    p.add_argument("--fig3-revolutions", type=float, default=d.fig3_revolutions, help="Figure 3 run length in periods")
    p.add_argument(
        "--lyapunov-periods",
        type=float,
        default=d.lyapunov_periods,
        help="periods over which the Lyapunov exponent of each Figure 3 run is measured (renormalised every period)",
    )
    p.add_argument("--every", type=int, default=d.every, help="sample the logs every this many steps")
    add_stepping_arguments(p)
    return p.parse_args(argv)


def settings_of(args: argparse.Namespace) -> LandscapeSettings:
    return LandscapeSettings(
        grid=args.grid,
        revolutions=args.revolutions,
        xi=args.xi,
        seed=args.seed,
        every=args.every,
        mu=tuple(float(m) for m in args.mu.split(",")),
        fig3_runs=args.fig3_runs,
        fig3_revolutions=args.fig3_revolutions,
        lyapunov_periods=args.lyapunov_periods,
    )


def report(study: LandscapeStudy) -> None:
    f4 = study.figure4
    print(f"Figure 4: {f4.converged_runs}/{f4.systems} runs converged; clusters:")
    for c in f4.clusters[:6]:
        print(f"  ({c['center'][0]:+.2f}, {c['center'][1]:+.2f})  {c['count']} runs")
    f3 = study.figure3
    print("Figure 3: mu, mean phase step per revolution (rad), largest Lyapunov exponents (1/s):")
    for m, step in f3.mean_phase_step_rad.items():
        print(f"  {m:>5}  {step:6.3f}  " + " ".join(f"{v:+.4f}" for v in f3.lyapunov_per_s[m]))


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    new_out_folder(args.out)
    name = "printed" if args.printed else args.preset
    config = with_settings(PRESETS[name](), args.set)
    study = landscape_study(config, args.out, settings_of(args), stepping_of(args), args.dt, name)
    plot_figure4(study, args.out / "fig4_landscape.png")
    plot_figure3(study, args.out / "fig3_poincare_mu.png")
    study.save(args.out / "summary.json")
    report(study)
    print(f"wrote {args.out}/fig4_landscape.png, fig3_poincare_mu.png, summary.json")
    return study.to_json()


if __name__ == "__main__":
    main()
