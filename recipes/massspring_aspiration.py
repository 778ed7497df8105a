"""E_d through a mass-spring exploration run: what the chaos scores and how low E_d is at each re-entry.

Reads the run folders that ``massspring_explore.py --out`` writes and prints, for their basic
systems (:mod:`neurobody.experiments.aspiration`):

* where the chaos is (the share of its samples near the in-phase point) and its score: the map's
  mean over the phases visited while mu > ``--mu-min``, on the run's own map and on every
  ``--map`` given (the chaos's phases do not depend on the map, so one run scores any), beside
  the stable waves' score P and ``E_d* = max P / G^-1(mu_c)`` (``--mu-c``, from
  ``massspring_lock.py``): over a long chaotic stretch E_d decays towards the chaos's score;
* the stretches outside the stable regime: their durations, E_d at the re-entry, and how many
  re-entries come with E_d below the run's ``E_d*`` (those can end on a wave for good);
* each basic system locked for good: E and E_d at its last entry, and where it ended.

    python recipes/massspring_aspiration.py runs/explore --map '0.5:[[-1.4,-1.3],[-0.76,2.06],[2.03,-0.82],[1.8,1.8]]'
"""

from __future__ import annotations

from pathlib import Path

from neurobody.experiments import cli
from neurobody.experiments.aspiration import AspirationSettings, aspiration_report


def main(argv: list[str] | None = None) -> list[dict]:
    p = cli.recipe_parser(__doc__)
    p.add_argument("runs", nargs="+", type=Path, help="output folders of massspring_explore.py")
    maps = {"flag": "--map", "action": "append", "type": str, "default": [], "metavar": "VARIANCE:CENTERS"}
    cli.add_settings_arguments(p, AspirationSettings, options={"maps": maps})
    args = cli.parse(p, argv)
    settings = cli.checked_settings(p, args, AspirationSettings)
    try:
        return [aspiration_report(folder, settings, print) for folder in args.runs]
    except ValueError as err:  # a map that does not fit a run's
        p.error(str(err))


if __name__ == "__main__":
    main()
