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

import argparse
from collections.abc import Sequence
from pathlib import Path

from neurobody.experiments.cheetah import CheetahSettings, cheetah_exploration, plot_cheetah_figures
from neurobody.experiments.robot_engine import one_thread
from neurobody.experiments.runs import new_out_folder

DEFAULT = CheetahSettings()


def parse_args(argv: Sequence[str] | None = None) -> tuple[Path, CheetahSettings]:
    d = DEFAULT
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/cheetah_explore"), help="output folder (new)")
    p.add_argument("--seeds", type=int, default=d.seeds, help="systems in the batch: half basic, half learning")
    p.add_argument("--duration", type=float, default=d.duration, help="simulated seconds")
    p.add_argument("--seed", type=int, default=d.seed, help="the first system's seed")
    p.add_argument("--tau", type=float, default=d.tau, help="CPG time constant (s); period = 8.1128 tau")
    p.add_argument("--every", type=int, default=d.every, help="record every this many control steps of 0.01 s")
    p.add_argument("--speed-scale", type=float, default=d.speed_scale, help="E per m/s (0.1: E = 1 at 10 m/s)")
    p.add_argument("--video-seconds", type=float, default=d.video_seconds, help="length of the best system's video")
    p.add_argument("--video-size", default="x".join(map(str, d.video_size)), help="frame size WxH")
    p.add_argument("--no-video", action="store_true", help="skip the replay and its video")
    args = p.parse_args(argv)
    try:
        width, height = (int(v) for v in args.video_size.lower().split("x"))
    except ValueError:
        p.error(f"--video-size must be WxH, got {args.video_size!r}")
    names = ("seeds", "duration", "seed", "tau", "every", "speed_scale", "video_seconds")
    try:
        settings = CheetahSettings(
            **{k: getattr(args, k) for k in names}, video=not args.no_video, video_size=(width, height)
        )
    except ValueError as err:
        p.error(str(err))
    return args.out, settings


def main(argv: Sequence[str] | None = None) -> dict:
    out, settings = parse_args(argv)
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
