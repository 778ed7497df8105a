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

from neurobody.experiments import cli
from neurobody.experiments.landscape import (
    LandscapeSettings,
    landscape_lines,
    landscape_study,
    plot_figure3,
    plot_figure4,
)


def main(argv: list[str] | None = None) -> dict:
    p = cli.recipe_parser(__doc__, "runs/massspring_landscape")
    p.add_argument("--dt", type=float, default=None, help="step (s); default: the configuration's (0.01)")
    cli.add_preset_arguments(p)
    cli.add_settings_arguments(p, LandscapeSettings)
    cli.add_stepping_arguments(p)
    args, settings = cli.start_study(p, argv, LandscapeSettings)
    name, config = cli.preset_config(args)
    study = landscape_study(config, args.out, settings, cli.stepping_of(args), args.dt, name)
    plot_figure4(study, args.out / "fig4_landscape.png")
    plot_figure3(study, args.out / "fig3_poincare_mu.png")
    study.save(args.out / "summary.json")
    print("\n".join(landscape_lines(study)))
    print(f"wrote {args.out}/fig4_landscape.png, fig3_poincare_mu.png, summary.json")
    return study.to_json()


if __name__ == "__main__":
    main()
