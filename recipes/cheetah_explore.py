"""dm_control's cheetah (TorchRL's ``DMControlEnv``, ``cheetah``/``run``) driven by the paper's
architecture with the speed performance, with and without reflex learning
(:mod:`neurobody.experiments.cheetah`; the body: :mod:`bodies.torchrl_body`).

Writes to ``--out`` (new): ``time_courses.png`` (E, E_d and mu of every system), ``distance.png``
(the forward distance over time), ``best_behaviour.mp4`` (the best system's last seconds, unless
``--no-video``), ``run/`` (the streamed TensorDict logs) and ``summary.json``.

    python recipes/cheetah_explore.py --out runs/cheetah              # 4 systems x 60 s
    python recipes/cheetah_explore.py --out runs/cheetah_long --seeds 8 --duration 600
"""

from __future__ import annotations

from collections.abc import Sequence

from neurobody.experiments import cli
from neurobody.experiments.cheetah import CheetahSettings, cheetah_exploration, plot_cheetah_figures
from neurobody.experiments.robot_engine import one_thread
from neurobody.experiments.runs import new_out_folder


def main(argv: Sequence[str] | None = None) -> dict:
    p = cli.recipe_parser(__doc__, "runs/cheetah_explore")
    cli.add_settings_arguments(p, CheetahSettings, options={"video_size": cli.VIDEO_SIZE})
    args = cli.parse(p, argv)
    settings = cli.checked_settings(p, args, CheetahSettings)
    out = args.out
    new_out_folder(out)
    one_thread()
    result = cheetah_exploration(settings, out)
    plot_cheetah_figures(result, out)
    result.save(out / "summary.json")
    print(
        f"cheetah: {settings.seeds} systems over {result.simulated_time_s:g} s; best E basic"
        f" {result.best_E['basic']:.3f}, learning {result.best_E['learning']:.3f}; wrote {out}"
    )
    return result.to_json()


if __name__ == "__main__":
    main()
