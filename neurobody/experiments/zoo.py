"""A zoo of bodies, one parameter set: the paper's architecture (Figure 1) with one
:class:`~neurobody.architectures.PaperConfig`, the robots'
(:func:`~neurobody.experiments.robot_engine.robot_config`: the working readings on tau = 0.2 s)
on bodies nobody tuned for it (Shim & Husbands 2015, section 5: the method "can be applied without
prior knowledge of the embodied morphology"; further work: "apply the method to a range of
simulated and real robots").

The bodies are robots of :mod:`~neurobody.experiments.robot_registry`: dm_control suite models
(:data:`~neurobody.experiments.robot_registry.SUITE_ROBOTS`, a muscle pair on every non-root
hinge, each as strong as the motor it replaces) and the paper's swimmer and quadruped. Every body
gets the same configuration, the speed performance of eqs (24)-(25) with ``speed_scale = 1`` (E in
m/s: no body is calibrated, and eq 9 reads E only through E / E_d, so the scale changes no
dynamics). Three arms per body, each of ``seeds`` systems over ``duration`` simulated seconds:

* ``explore``: the exploration (:func:`~neurobody.experiments.robot_engine.explore`), half the
  systems basic, half learning, system ``b`` from the random CPG phases of seed ``seed + b``;
* ``open_loop``: the same CPGs from the same random phases with the sensory loop cut, mu held at 0
  and no learning (:func:`~neurobody.experiments.robot_engine.open_loop_config`): what the body
  does without feedback and without the bifurcation;
* ``cma_es``: CMA-ES over the open loop's pair phases
  (:func:`~neurobody.experiments.evolution.evolve`), each run's episodes summing to ``duration``
  (equal simulated time); its best controller is then held for ``duration`` s to measure its
  distance (that run is a measurement, not counted in the search's budget).

Every arm is measured from its centre-of-mass samples in the same way
(:mod:`~neurobody.analysis.zoo_stats`): the best E of eqs (24)-(25) (for CMA-ES: of the held
best controller), the best net speed over ``window_periods`` CPG periods (for CMA-ES: its best
episode's fitness, the same measure over the same window) and the net distance, each a mean over
systems with its 95% bootstrap interval. The explore arm's best behaviour is replayed and
rendered (``<body>/best_behaviour.mp4`` and a strip of its frames). A body whose simulation
diverges is reported as failed with the error, not forced.

:func:`zoo_study` writes ``<out>/<body>/body.json`` as each body ends (a killed study goes on with
the bodies not done), then ``summary.json``, ``zoo.md`` and the figures.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import torch

from bodies.mujoco import BodyUnstableError

from ..analysis.plotting_zoo import plot_frame_strip, plot_zoo_arms
from ..analysis.robot_stats import Behaviour
from ..analysis.zoo_stats import arm_summary, best_window_speed, net_distance, speed_performance, zoo_table
from ..architectures import paper_circuit
from ..body import HeldBody
from ..simulator import Simulator
from .evolution import EvolutionSettings, evolve
from .results import Result
from .robot_engine import (
    RobotSettings,
    check_stepping,
    explore,
    frames_to_render,
    learning_split,
    open_loop_config,
    replay,
    robot_config,
    save_video,
    seeded_phases,
)
from .robot_registry import Robot, load_robot

__all__ = ["LEFT_OUT", "ZOO_BODIES", "ZooSettings", "ZooStudy", "held_run", "zoo_body", "zoo_study"]

log = logging.getLogger("neurobody.zoo")

#: The zoo's bodies, names of :func:`~neurobody.experiments.robot_registry.load_robot`.
ZOO_BODIES = (
    "suite_cheetah",
    "suite_walker",
    "suite_hopper",
    "suite_fish",
    "suite_swimmer6",
    "suite_quadruped",
    "suite_quadruped_yaw",
    "swimmer",
    "quadruped",
)
#: dm_control suite bodies left out of the zoo, and why.
LEFT_OUT = {
    "acrobot": "fixed base (its shoulder hangs from the world): no locomotion, the speed performance is 0 for any"
    " periodic swing; a task performance (swing-up height) would be another E",
    "finger": "fixed base, and its one free body (the spinner) is a passive hinge on the world: no locomotion",
    "reacher": "fixed base (shoulder on the world, one muscled joint): no locomotion, the task is a reach",
}


@dataclass(frozen=True)
class ZooSettings:
    """The sizes of a zoo study.

    Attributes:
        bodies: the bodies (names of :func:`~neurobody.experiments.robot_registry.load_robot`).
        seeds: systems per arm (the exploration's half basic, half learning: even, >= 2).
        duration: simulated seconds per system in every arm (the CMA-ES runs' budget).
        seed: system ``b`` draws its random CPG phases (and CMA-ES run ``b`` its start) with
            ``seed + b``.
        window_periods: the window of the best-speed measure, in CPG periods; the CMA-ES episodes
            last twice that (their fitness is the speed over their second half).
        checkpoint: seconds between the exploration's replay checkpoints.
        window: seconds of the replayed best behaviour (the MP4).
        video: render the best behaviour (MP4 and a strip of frames).
        video_size: frame size (width, height), multiples of 16.
        frame_every: render every this many control steps.
        strip_frames: frames in the strip.
        population: CMA-ES's candidates per generation (``None``: its ``4 + 3 ln d``).
        stepping: the neural steps (:data:`~neurobody.experiments.robot_engine.STEPPING`).
    """

    bodies: tuple[str, ...] = ZOO_BODIES
    seeds: int = 8
    duration: float = 120.0
    seed: int = 0
    window_periods: float = 1.0
    checkpoint: float = 10.0
    window: float = 6.0
    video: bool = True
    video_size: tuple[int, int] = (320, 240)
    frame_every: int = 3
    strip_frames: int = 5
    population: int | None = None
    stepping: str = "fused"

    def __post_init__(self) -> None:
        check_stepping(self.stepping)
        if self.seeds < 2 or self.seeds % 2:
            raise ValueError("seeds must be an even number >= 2 (the exploration is half basic, half learning)")
        if not self.bodies:
            raise ValueError("bodies must name at least one body")
        for name in ("duration", "window_periods", "checkpoint", "window"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.frame_every < 1 or self.strip_frames < 1:
            raise ValueError("frame_every and strip_frames must be >= 1")


@dataclass
class ZooStudy(Result):
    """A zoo study's result (``summary.json`` of ``recipes/zoo_explore.py``): each body's entry
    (:func:`zoo_body`), the bodies left out and why, the table, the configuration and settings."""

    bodies: list[dict[str, Any]]
    left_out: dict[str, str]
    table: str
    config: dict[str, Any]
    settings: dict[str, Any]
    wall_s: float


def _robot_settings(s: ZooSettings) -> RobotSettings:
    """The exploration arm's settings: the zoo's value of every field the two settings share (the
    sizes, the replay, the video, the stepping), E in m/s; the others keep RobotSettings' defaults."""
    shared = {f.name for f in fields(RobotSettings)} & {f.name for f in fields(ZooSettings)}
    return RobotSettings(**{name: getattr(s, name) for name in shared}, speed_scale=1.0)


def held_run(robot: Robot, phases: torch.Tensor, duration: float, settings: RobotSettings) -> dict[str, np.ndarray]:
    """The CPGs held at ``phases [B, n]`` (:func:`~neurobody.experiments.robot_engine.open_loop_config`)
    driving ``robot`` for ``duration`` s: the sample times ``[T]`` and centre of mass ``[B, T, 3]``."""
    body = robot.make_body(len(phases))
    config = open_loop_config(robot.tau, speed_scale=settings.speed_scale or 1.0)
    circuit = paper_circuit(HeldBody.like(body), config, initial_phase=phases)
    sim = Simulator(
        circuit,
        config.dt,
        record=["body.com_pos"],
        every=settings.every,
        control_steps=settings.control_steps,
        body=body,
        progress=False,
        stepping=settings.stepping,
    )
    try:
        run = sim.run(circuit.initial_state(len(phases)), duration, progress=False)
    finally:
        body.close()
    return {"time": run.records["time"][0].numpy(), "com": run.records["body", "com_pos"].numpy()}


def _measures(time_s: np.ndarray, com: np.ndarray, period: float, window: float, seed: int) -> dict[str, Any]:
    e = speed_performance(time_s, com, 5 * period)
    return {
        "best_E": arm_summary(e.max(axis=1), seed),
        "best_speed": arm_summary(best_window_speed(time_s, com, window), seed),
        "distance": arm_summary(net_distance(com), seed),
    }


def _render(robot, rs, config, context, records, checkpoints, out: Path, s: ZooSettings) -> dict[str, Any]:
    """The explore arm's best moment (the highest E) replayed and rendered into ``out``."""
    e = records["performance", "E"][..., 0]
    b = int(e.max(dim=1).values.argmax())
    k = int(e[b].argmax())
    behaviour = Behaviour(b, float(records["time"][b, k]), float(e[b, k]), None)
    again = replay(robot, rs, config, context, records, checkpoints, behaviour, frames_to_render(rs, config))
    entry: dict[str, Any] = {
        "system": b,
        "time_s": behaviour.time,
        "E": behaviour.e,
        "replay_deviation": again.deviation,
    }
    entry["render_error"] = again.render_error
    if again.frames:
        entry["video"] = save_video(
            out / "best_behaviour.mp4", again.frames, config.dt * rs.control_steps, s.frame_every
        )
        pick = np.linspace(0, len(again.frames) - 1, min(s.strip_frames, len(again.frames))).round().astype(int)
        plot_frame_strip(
            [again.frames[i] for i in pick],
            [again.frame_times[i] for i in pick],
            out / "strip.png",
            f"{robot.name}: the best behaviour (system {b}, E = {behaviour.e:.3g} m/s)",
        )
        entry["strip"] = "strip.png"
    return entry


def zoo_body(robot: Robot, settings: ZooSettings, out: Path) -> dict[str, Any]:
    """The three arms on ``robot`` (the module docstring), written to ``out``; its entry: the
    body's pairs, physics step and camera, each arm's measures, the best behaviour's replay."""
    s, out = settings, Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rs = _robot_settings(s)
    started = time.perf_counter()
    config = robot_config(robot.tau, speed_scale=1.0, learning=learning_split(s.seeds))
    period, window = config.period, s.window_periods * config.period
    probe = robot.make_body(1)
    entry: dict[str, Any] = {
        "name": robot.name,
        "pairs": probe.n_muscles // 2,
        "joints": [p.joint for p in probe.muscle_map],
        "stiffness_scale": [p.stiffness_scale for p in probe.muscle_map],
        "physics_dt": probe.physics_dt,
        "period_T_s": period,
    }
    probe.close()
    try:
        context, records, checkpoints = explore(robot, rs, config)
        com = records["body", "com_pos"].numpy()
        t = records["time"][0].numpy()
        arms = {"explore": _measures(t, com, period, window, s.seed)}
        arms["explore"]["simulated_E_max"] = arm_summary(records["performance", "E"][..., 0].max(dim=1).values, s.seed)
        entry["best_behaviour"] = _render(robot, rs, config, context, records, checkpoints, out, s) if s.video else None
        context.body.close()
        phases = seeded_phases(s.seed, s.seeds, len(robot.gait_phases))
        held = held_run(robot, phases, s.duration, rs)
        arms["open_loop"] = _measures(held["time"], held["com"], period, window, s.seed)
        search = evolve(
            robot,
            EvolutionSettings(
                seeds=s.seeds,
                seed=s.seed,
                budget=s.duration,
                episode_periods=2 * s.window_periods,
                verify_periods=2 * s.window_periods,
                population=s.population,
                stepping=s.stepping,
            ),
            1.0,
            progress=False,
        )
        best_phases = torch.stack([torch.as_tensor(b["pair_phases_rad"]) for b in search.best])
        best_phases = torch.stack([best_phases, best_phases + np.pi], dim=-1).reshape(s.seeds, -1)
        held = held_run(robot, best_phases.to(torch.float64), s.duration, rs)
        arms["cma_es"] = _measures(held["time"], held["com"], period, window, s.seed)
        arms["cma_es"]["best_speed"] = arm_summary(np.nanmax(search.e, axis=1), s.seed)
        arms["cma_es"]["episodes_per_run"] = int(search.e.shape[1])
        arms["cma_es"]["generations"] = search.generations
        arms["cma_es"]["best"] = search.best
        entry["arms"] = arms
    except BodyUnstableError as err:
        entry["failed"] = f"the simulation diverged under the muscles ({err})"
        log.warning("%s: %s", robot.name, entry["failed"])
    entry["wall_s"] = time.perf_counter() - started
    (out / "body.json").write_text(json.dumps(entry, indent=1, default=float))
    return entry


def zoo_study(settings: ZooSettings, out: Path) -> ZooStudy:
    """Every body of ``settings.bodies`` (:func:`zoo_body`, into ``out / <body>``; a body whose
    ``body.json`` is there already is loaded, not run again), the table and the figures
    (``best_speed.png``, ``distance.png``)."""
    s, out = settings, Path(out)
    started = time.perf_counter()
    # one configuration for every body: the robots' time constant (0.2 s for each of them)
    taus = {load_robot(name).tau for name in s.bodies}
    if len(taus) != 1:
        raise ValueError(f"the zoo's bodies must share one CPG time constant, got {sorted(taus)}")
    config = robot_config(taus.pop(), speed_scale=1.0).summary()
    bodies = []
    for name in s.bodies:
        saved = out / name / "body.json"
        if saved.is_file():
            bodies.append(json.loads(saved.read_text()))
            continue
        log.info("zoo: %s", name)
        bodies.append(zoo_body(load_robot(name), s, out / name))
    table = zoo_table(bodies, LEFT_OUT)
    (out / "zoo.md").write_text(table + "\n")
    if any(not b.get("failed") for b in bodies):
        tag = f"{s.seeds} systems per arm, {s.duration:g} s each; 95% intervals over systems"
        plot_zoo_arms(
            bodies, "best_speed", out / "best_speed.png", f"best speed over {s.window_periods:g} T (m/s), {tag}"
        )
        plot_zoo_arms(bodies, "distance", out / "distance.png", f"distance (m), {tag}")
    return ZooStudy(bodies, LEFT_OUT, table, config, asdict(s), time.perf_counter() - started)
