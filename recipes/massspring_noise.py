"""Exploration under noise (beyond the paper; its sections 5-6 ask that the method cope with
noise): the mass-spring exploration of sections 4.3-4.4, basic against learning, with sensor
noise on the afferents and motor noise on the alpha commands (Ornstein-Uhlenbeck processes of
stationary standard deviation ``--levels`` and correlation time ``--tau``, a seeded stream per
system), at each level and on each seed set (:mod:`neurobody.experiments.noise`).

Per level: whether the two rotating waves still hold (Figure 4's grid at mu = 0); per level and
seed set: the mechanism test and claim (e) (learning - basic, 95% bootstrap intervals over
systems), and the search against no noise (noise - none, per kind: visits, best E, visits
reaching E >= 0.9, time in A), the test of stochastic resonance.

    python recipes/massspring_noise.py --out runs/massspring_noise        # 3 levels x 2 seed sets
    python recipes/massspring_noise.py --periods 50 --seeds 2 --seed-sets 0 --wave-grid 2 --out runs/noise_tiny
    python recipes/massspring_noise.py --report runs/massspring_noise   # the tables and figure again

Writes ``summary.json`` (:class:`~neurobody.experiments.noise.NoiseStudy`), ``statistics.md``
(the tables), ``noise_levels.png`` (best E, visits reaching E >= 0.9 and A-visit residence per
level, basic and learning, a point per seed set) and ``runs/`` (each exploration's records).
"""

from __future__ import annotations

from pathlib import Path

import torch

from neurobody.experiments import cli
from neurobody.experiments.noise import NoiseSettings, NoiseStudy, noise_study, plot_noise_study, statistics_table
from neurobody.experiments.runs import new_out_folder


def main(argv: list[str] | None = None) -> dict:
    p = cli.recipe_parser(__doc__, "runs/massspring_noise")
    cli.add_settings_arguments(p, NoiseSettings)
    cli.add_stepping_arguments(p)
    p.add_argument("--report", type=Path, metavar="RUN", help="write a finished study's tables and figure again")
    args = cli.parse(p, argv)
    settings = cli.checked_settings(p, args, NoiseSettings)
    torch.set_num_threads(args.threads)
    if args.report is not None:
        args.out, study = args.report, NoiseStudy.load(args.report / "summary.json")
    else:
        new_out_folder(args.out)
        study = noise_study(settings, args.out, cli.stepping_of(args))
        study.save(args.out / "summary.json")
    table = statistics_table(study)
    (args.out / "statistics.md").write_text(table + "\n")
    plot_noise_study(study, args.out / "noise_levels.png")
    print(table)
    print(f"wrote statistics.md and noise_levels.png beside {args.out}/summary.json (study: {study.wall_s:.0f} s)")
    return study.to_json()


if __name__ == "__main__":
    main()
