"""How far the mass-spring's phases wander at fixed mu, over a grid of parameters (one batch).

Figure 3 asks whether the rotating waves hold at a given mu and whether the chaos near mu = 1
"briskly wanders around phase space" (one merged chaotic attractor) or stays next to the waves.
Every combination of the ``--axis`` values (PaperConfig fields, ``fixed_mu`` among them) runs
``--runs`` times from random phases, learning off, all in one batch; over the second half of
each run the recipe measures the phase change per revolution (rad) and the share of the 10 x 10
cells of the torus its Poincare points visit (a point per revolution;
:mod:`neurobody.experiments.wander`).

Writes ``wander.json``, ``wander.png`` (cells visited against the phase change, per run) and
prints the table.

    python recipes/massspring_wander.py --axis fixed_mu=0.9,1 --axis g=0.1,0.4,0.6 --axis damping=0.5,2
    python recipes/massspring_wander.py --preset working --axis fixed_mu=1 --axis eps_coupling=0.022,0.044,0.088
"""

from __future__ import annotations

from neurobody.architectures.paper import PRESETS
from neurobody.experiments import cli
from neurobody.experiments.wander import WanderSettings, wander_study


def main(argv: list[str] | None = None) -> dict:
    p = cli.recipe_parser(__doc__, "runs/massspring_wander")
    repeated = {"action": "append", "type": str, "default": []}
    options = {"preset": {"choices": tuple(PRESETS)}, "axis": repeated | {"metavar": "FIELD=V1,V2,..."}}
    options["settings"] = repeated | {"flag": "--set", "metavar": "FIELD=JSON"}
    cli.add_settings_arguments(p, WanderSettings, options=options)
    cli.add_stepping_arguments(p)
    args, settings = cli.start_study(p, argv, WanderSettings)
    summary = wander_study(settings, args.out, cli.stepping_of(args), print)
    print(f"wrote {args.out}/wander.json, wander.png ({summary['wall_s']:.0f} s)")
    return summary


if __name__ == "__main__":
    main()
