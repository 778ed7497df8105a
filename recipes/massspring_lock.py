"""Lock analysis of the mass-spring configurations: can the exploration ever leave a stable wave?

For each preset (:data:`neurobody.architectures.paper.PRESETS`): the two stable rotating waves
(a small landscape at mu = 0), their performance P on the configuration's map, the smallest mu
at which each wave is left (runs held at a ladder of fixed mu, started on the wave), and the
E_d a system sitting on the wave needs to leave it (E / E_d below G^-1(mu_c), eq 9)
(:mod:`neurobody.experiments.lock`). Writes ``lock.json`` and prints the table.

    python recipes/massspring_lock.py                            # authors_aspiration, exploring, working
    python recipes/massspring_lock.py --presets working --runs 4
"""

from __future__ import annotations

from dataclasses import replace

from neurobody.experiments import cli
from neurobody.experiments.lock import LockSettings, lock_study


def main(argv: list[str] | None = None) -> dict:
    p = cli.recipe_parser(__doc__, "runs/massspring_lock")
    cli.add_settings_arguments(p, LockSettings)
    cli.add_stepping_arguments(p)
    args, settings = cli.start_study(p, argv, LockSettings)
    # held runs of a minute each: no progress bars
    found = lock_study(settings, args.out, replace(cli.stepping_of(args), progress=False).options(), print)
    print(f"wrote {args.out}/lock.json")
    return found


if __name__ == "__main__":
    main()
