"""A zoo of bodies, one parameter set (:mod:`neurobody.experiments.zoo`): the paper's architecture
with the robots' one :class:`~neurobody.architectures.PaperConfig` on dm_control suite bodies
nobody tuned for it (cheetah, walker, hopper, fish, swimmer6, quadruped) and on the paper's
swimmer and quadruped, each explored (half basic, half learning) against open-loop CPGs from the
same random phases and against CMA-ES over the open loop's phases at equal simulated time.

Writes to ``--out`` (new, or ``--resume`` one): ``<body>/body.json`` (each body's measures, as it
ends), ``<body>/best_behaviour.mp4`` and ``<body>/strip.png`` (the exploration's best behaviour),
``zoo.md`` (the table), ``best_speed.png`` and ``distance.png`` (the arms per body, 95% intervals
over systems) and ``summary.json``.

    python recipes/zoo_explore.py --out runs/zoo                            # 8 systems x 120 s per arm
    python recipes/zoo_explore.py --out runs/zoo_small --seeds 2 --duration 20 --no-video
    python recipes/zoo_explore.py --resume runs/zoo                         # the bodies not done yet
"""

from __future__ import annotations

from collections.abc import Sequence

from neurobody.experiments import cli
from neurobody.experiments.robot_engine import STEPPING, one_thread
from neurobody.experiments.runs import new_study
from neurobody.experiments.zoo import ZooSettings, zoo_study


def main(argv: Sequence[str] | None = None) -> dict:
    p = cli.recipe_parser(__doc__, "runs/zoo_explore")
    options = {"video_size": cli.VIDEO_SIZE, "stepping": {"choices": list(STEPPING)}}
    cli.add_settings_arguments(p, ZooSettings, options=options)
    args, resume = cli.parse_study(p, argv)
    settings = cli.checked_settings(p, args, ZooSettings)
    out = args.out
    new_study(out, args, resume)
    one_thread()
    result = zoo_study(settings, out)
    result.save(out / "summary.json")
    print(result.table)
    print(f"zoo: {len(settings.bodies)} bodies, {settings.seeds} systems per arm, {settings.duration:g} s; wrote {out}")
    return result.to_json()


if __name__ == "__main__":
    main()
