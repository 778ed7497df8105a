"""dm_control's cheetah (through TorchRL's ``DMControlEnv``) explored by the paper's architecture,
with and without reflex learning: the cheetah as an external body (:mod:`bodies.torchrl_body`),
each of its six actuated joints driven by an antagonistic pair of the paper's muscles (12
CPG-muscle units), the speed performance of eqs (24)-(25) on its forward velocity.

The neural parameters are the robots' (:func:`~neurobody.experiments.robot_engine.robot_config`: the
mass-spring's, on the time scale ``tau``). ``speed_scale = 0.1`` makes E = 1 at 10 m/s, the speed
at which dm_control's ``run`` task gives its full reward. Half the batch learns (eqs 11-12), half
does not; system ``b`` starts from CPG phases drawn with seed ``seed + b`` and a body reset from
the ``b``-th seed of the environment's seed chain. The best system (the highest E) is replayed
alone, which retraces the batch exactly, to render the last seconds of its run as a video.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
from torch import Tensor
from torchrl.envs import DMControlEnv, SerialEnv

from bodies.torchrl_body import MuscleMap, TorchRLBody, dm_control_map

from ..analysis.plotting_locomotion import plot_distance, plot_time_courses
from ..analysis.plotting_robots import kind_columns
from ..architectures import paper_circuit
from ..body import HeldBody
from ..simulator import Simulator
from .results import Result, unsaved
from .robot_engine import learning_split, robot_config, save_video, seeded_phases

__all__ = ["CheetahExploration", "CheetahSettings", "cheetah_exploration", "plot_cheetah_figures"]

#: The cheetah's control step (s): dm_control's, one neural step of the paper's 0.01 s.
CONTROL_STEP = 0.01
RECORD = ("performance.E", "controller.mu", "controller.E_d", "body.com_pos", "body.com_vel")


@dataclass(frozen=True)
class CheetahSettings:
    """The sizes of a cheetah exploration.

    Attributes:
        seeds: systems in the batch: half basic, half learning (an even number >= 2).
        duration: simulated seconds.
        seed: the first system's CPG phase seed and the environment's first seed.
        tau: the CPG time constant (s); period = 8.1128 tau.
        every: record every this many steps of 0.01 s (the cheetah's control step).
        speed_scale: E per m/s of forward speed.
        video: render the best system's last ``video_seconds`` to an MP4.
        video_seconds: the length of the video (s).
        video_size: frame (width, height), multiples of 16.
        frame_every: render every this many control steps.
    """

    seeds: int = 4
    duration: float = 60.0
    seed: int = 0
    tau: float = 0.2
    every: int = 10
    speed_scale: float = 0.1
    video: bool = True
    video_seconds: float = 8.0
    video_size: tuple[int, int] = (320, 240)
    frame_every: int = 2

    def __post_init__(self) -> None:
        if self.seeds < 2 or self.seeds % 2:
            raise ValueError("seeds must be an even number >= 2 (half basic, half learning)")
        if not self.duration > 0 or self.every < 1 or self.frame_every < 1:
            raise ValueError("duration must be > 0, every and frame_every >= 1")


@dataclass
class CheetahExploration(Result):
    """A cheetah exploration's result (``summary.json`` of ``recipes/cheetah_explore.py``)."""

    simulated_time_s: float
    seeds: dict[str, list[int]]
    best_E: dict[str, float]
    distance_m: dict[str, list[float]]
    best_system: int
    best_system_learning: bool
    replay_max_abs_E_difference: float | None
    video: str | None
    render_error: str | None
    tau: float
    speed_scale: float
    control_step_s: float
    exploration_wall_s: float
    config: dict[str, Any]
    settings: dict[str, Any]
    figures: dict[str, Any] | None = unsaved()


def _cheetah() -> DMControlEnv:
    # dm_control's 1000-step limit would end a run after 10 s
    return DMControlEnv("cheetah", "run", time_limit=math.inf)


def _seeds(first: int, n: int) -> list[int]:
    """The seeds a ``SerialEnv`` of ``n`` bodies seeded with ``first`` gives its bodies."""
    seeds, seed = [], first
    for _ in range(n):
        seeds.append(seed)
        seed = _cheetah().set_seed(seed)
    return seeds


class _Renderer(TorchRLBody):
    """A single cheetah that renders a frame every ``every`` control steps from ``start`` (s) on."""

    def __init__(self, env: DMControlEnv, muscle_map: MuscleMap, size: tuple[int, int], every: int, start: float):
        self.size, self.every, self.start = size, every, start
        self.frames: list[np.ndarray] = []
        self.render_error: str | None = None
        self._count = 0
        super().__init__(env, muscle_map)

    def advance(self, command: Tensor, duration: float) -> None:
        super().advance(command, duration)
        self._count += 1
        if self.render_error or self.time < self.start - 1e-9 or self._count % self.every:
            return
        try:
            width, height = self.size
            self.frames.append(self.env._env.physics.render(height, width, camera_id=0))
        except Exception as err:  # noqa: BLE001 - any GL failure: no backend, keep the run, skip the frames
            self.render_error = str(err)


def _run(body: TorchRLBody, learning: Tensor, phases: Tensor, settings: CheetahSettings, out: Path | None):
    config = robot_config(settings.tau, speed_scale=settings.speed_scale, learning=learning)
    circuit = paper_circuit(HeldBody.like(body), config, initial_phase=phases)
    sim = Simulator(circuit, config.dt, record=RECORD, every=settings.every, control_steps=1, body=body, progress=False)
    return sim.run(circuit.initial_state(len(phases)), settings.duration, out_dir=out), config


def cheetah_exploration(settings: CheetahSettings, out: Path) -> CheetahExploration:
    """The exploration (its run saved in ``out / "run"``) and, with ``settings.video``, the best
    system's replay rendered to ``out / "best_behaviour.mp4"``."""
    s, out = settings, Path(out)
    half = s.seeds // 2
    learning = learning_split(s.seeds)
    muscle_map = dm_control_map(_cheetah())
    phases = seeded_phases(s.seed, s.seeds, muscle_map.n_muscles)
    env = SerialEnv(s.seeds, _cheetah)
    env.set_seed(s.seed)
    started = time.perf_counter()
    run, config = _run(TorchRLBody(env, muscle_map, control_dt=CONTROL_STEP), learning, phases, s, out / "run")
    wall = time.perf_counter() - started
    env.close()
    e = run.records["performance", "E"][..., 0]
    x = run.records["body", "com_pos"][..., 0]
    best = int(e.max(dim=1).values.argmax())
    video = render_error = deviation = None
    if s.video:
        single = _cheetah()
        single.set_seed(_seeds(s.seed, s.seeds)[best])
        body = _Renderer(single, muscle_map, s.video_size, s.frame_every, s.duration - s.video_seconds)
        replay, _ = _run(body, learning[best : best + 1], phases[best : best + 1], s, None)
        deviation = float((replay.records["performance", "E"][0, :, 0] - e[best]).abs().max())
        render_error = body.render_error
        video = save_video(out / "best_behaviour.mp4", body.frames, CONTROL_STEP, s.frame_every)
    basic, learners = range(half), range(half, s.seeds)
    return CheetahExploration(
        simulated_time_s=float(run.t),
        seeds={"basic": [s.seed + b for b in basic], "learning": [s.seed + b for b in learners]},
        best_E={"basic": float(e[:half].max()), "learning": float(e[half:].max())},
        distance_m={"basic": x[:half, -1].tolist(), "learning": x[half:, -1].tolist()},
        best_system=best,
        best_system_learning=bool(learning[best] > 0),
        replay_max_abs_E_difference=deviation,
        video=video,
        render_error=render_error,
        tau=s.tau,
        speed_scale=s.speed_scale,
        control_step_s=CONTROL_STEP,
        exploration_wall_s=wall,
        config=config.summary(),
        settings=asdict(s),
        figures={"run": run, "columns": kind_columns(s.seeds)},
    )


def plot_cheetah_figures(result: CheetahExploration, out: Path) -> None:
    """``time_courses.png`` (E, E_d and mu of every system) and ``distance.png`` (the forward
    distance over time) of a :func:`cheetah_exploration` computed in this process."""
    if result.figures is None:
        raise ValueError("a loaded CheetahExploration holds no records: plot one computed in this process")
    run, columns = result.figures["run"], result.figures["columns"]
    rec = run.records
    t = rec["time"][0].numpy()
    tag = f"cheetah, τ = {result.tau:g} s, E = {result.speed_scale:g} · |v̄| (m/s)"
    plot_time_courses(
        t,
        rec["performance", "E"].numpy(),
        rec["controller", "E_d"].numpy(),
        rec["controller", "mu"].numpy(),
        columns,
        Path(out) / "time_courses.png",
        title=tag,
    )
    plot_distance(t, rec["body", "com_pos"][..., 0].numpy(), columns, Path(out) / "distance.png", title=tag)
