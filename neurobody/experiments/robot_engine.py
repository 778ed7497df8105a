"""The exploration engine of the robot studies (Shim & Husbands 2015, sections 4.5-4.6): what the
exploration (:mod:`~neurobody.experiments.robots`), the damage study
(:mod:`~neurobody.experiments.damage`), the evolutionary baseline
(:mod:`~neurobody.experiments.evolution`) and the cheetah (:mod:`~neurobody.experiments.cheetah`)
share.

* :func:`setup_exploration`: the time scale, the performance scale and the neural parameters of
  a batch half basic, half learning (:func:`learning_split`), each system from its own seed
  (:func:`seeded_phases`); :func:`calibrated_scale` measures the hand-set gait (:func:`calibrate`).
* :func:`explore`: the exploration in checkpointed segments, each a run folder of its own, so a
  killed study goes on where it stopped, bit for bit.
* :func:`replay`: a behaviour run again from the last checkpoint before it with every control step
  recorded, one system traced (:class:`Tracer`) and rendered with its trails (:class:`Frames`); the
  replay's E equals the exploration's at every common sample.
* :func:`save_video`, :func:`one_thread`.
"""

from __future__ import annotations

import math
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDict
from torch import Tensor
from tqdm.auto import tqdm

from bodies.mujoco import MujocoBody, write_video

from ..analysis.locomotion import path_metrics
from ..analysis.plotting_robots import trail_colours
from ..analysis.robot_stats import Behaviour, Replay
from ..architectures import PaperConfig, paper_circuit
from ..architectures.paper import PRESETS
from ..blocks.constants import PERIOD
from ..body import ExternalBody, HeldBody
from ..circuit import Circuit
from ..recording import Run
from ..simulator import Simulator
from ..stepping import MODES, mode_of
from .robot_registry import Robot

__all__ = [
    "CALIBRATION_PERIODS",
    "CALIBRATION_TRANSIENT",
    "EXPLORATION_KEYS",
    "REPLAY_KEYS",
    "STEPPING",
    "TRAIL_PERIODS",
    "Checkpoint",
    "Context",
    "ExplorationSetup",
    "Frames",
    "RobotSettings",
    "Tracer",
    "calibrate",
    "calibrated_scale",
    "check_stepping",
    "close_exploration",
    "explore",
    "frames_to_render",
    "learning_split",
    "one_thread",
    "open_loop_config",
    "replay",
    "robot_config",
    "run_exploration",
    "save_records",
    "save_video",
    "seeded_phases",
    "setup_exploration",
]

#: What the exploration records (every ``--every`` neural steps) and what a replay records (every
#: control step).
EXPLORATION_KEYS = ("performance.E", "controller.mu", "controller.E_d", "phase.phi", "body.com_pos")
REPLAY_KEYS = ("performance.E", "controller.mu", "cpg.x", "body.ib", "body.com_pos")
#: The hand-set gait's calibration run, in CPG periods, and the transient it leaves out.
CALIBRATION_PERIODS, CALIBRATION_TRANSIENT = 12, 4
#: Trails drawn on a frame cover this many CPG periods.
TRAIL_PERIODS = 1.5
#: the stepping modes a robot study may ask for (:data:`neurobody.stepping.MODES`' names)
STEPPING = tuple(mode.value for mode in MODES)


def check_stepping(stepping: str) -> None:
    """Refuse a stepping mode that is not one of :data:`STEPPING`, naming it."""
    mode_of(stepping)


@dataclass(frozen=True)
class RobotSettings:
    """The sizes of a robot exploration.

    Attributes:
        seeds: systems in the batch: half basic, half learning (an even number >= 2).
        duration: simulated seconds of exploration.
        seed: the first system's seed (system b uses seed + b).
        tau: CPG time constant (s; ``None``: the robot's); period = 8.1128 tau.
        control_steps: neural steps of 0.01 s per control step.
        every: record the exploration every this many neural steps (a multiple of control_steps).
        checkpoint: seconds between the replay checkpoints.
        speed_scale: E per m/s (``None``: 1 / the hand-set gait's speed, measured first).
        window: seconds of each replayed behaviour.
        snapshots: snapshots in the snapshot figure.
        video_size: frame size (width, height), multiples of 16.
        frame_every: render every this many control steps.
        video: render frames and the MP4.
        stepping: the neural steps (one of :data:`STEPPING`, :mod:`neurobody.stepping`):
            ``"fused"`` into one C++ loop with the physics inside (seconds to compile),
            ``"eager"``, or a torch.compile'd mode.
        stroke_filter: :attr:`~neurobody.architectures.PaperConfig.stroke_filter`, the second
            low-pass on E (CPG periods; ``None``: eqs 24-25 as printed).
        preset: the neural readings, a name of :data:`~neurobody.architectures.paper.PRESETS`
            (``"working"``: every printed value with the text's readings).
    """

    seeds: int = 8
    duration: float = 150.0
    seed: int = 0
    tau: float | None = None
    control_steps: int = 2
    every: int = 10
    checkpoint: float = 5.0
    speed_scale: float | None = None
    window: float = 8.0
    snapshots: int = 5
    video_size: tuple[int, int] = (512, 384)
    frame_every: int = 2
    video: bool = True
    stepping: str = "fused"
    stroke_filter: float | None = None
    preset: str = "working"

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {self.preset!r}")
        check_stepping(self.stepping)
        if self.seeds < 2 or self.seeds % 2:
            raise ValueError("seeds must be an even number >= 2 (half basic, half learning)")
        if self.every % self.control_steps:
            raise ValueError("every must be a multiple of control_steps")
        if self.stroke_filter is not None and not self.stroke_filter > 0:
            raise ValueError(f"stroke_filter must be > 0 periods (or None), got {self.stroke_filter}")


@dataclass
class Checkpoint:
    """The state of the whole batch after ``step`` neural steps: neural and MuJoCo."""

    step: int
    state: TensorDict
    physics: np.ndarray


@dataclass
class Context:
    """What an exploration leaves for its replays: the body (in its final state), the circuit,
    the exploration's wall-clock seconds and its co-simulation scheme."""

    body: MujocoBody
    circuit: Circuit
    wall_s: float
    scheme: str


@dataclass(frozen=True)
class Frames:
    """What to render: frames ``width`` x ``height`` every ``every`` control steps from ``start``
    (s) on, each with the last ``trail`` control steps of site positions drawn."""

    width: int
    height: int
    every: int
    trail: int
    start: float = 0.0


@dataclass(frozen=True)
class ExplorationSetup:
    """A study's time scale and neural parameters (:func:`setup_exploration`).

    Attributes:
        tau: the CPG time constant (s).
        speed_scale: E per m/s.
        gait: the hand-set gait's calibration (:func:`calibrate`; ``None``: the scale was given).
        learning: the learning switch of each system ``[seeds]`` (:func:`learning_split`).
        config: the neural parameters (:func:`robot_config`).
    """

    tau: float
    speed_scale: float
    gait: dict | None
    learning: Tensor
    config: PaperConfig


def seeded_phases(seed: int, batch: int, n: int) -> Tensor:
    """Random initial CPG phases ``[batch, n]`` in (-pi, pi): system ``b``'s drawn with seed
    ``seed + b``, so a system's start does not depend on the batch it runs in."""
    return torch.stack(
        [
            math.pi * (2 * torch.rand(n, generator=torch.Generator().manual_seed(seed + b), dtype=torch.float64) - 1)
            for b in range(batch)
        ]
    )


def learning_split(seeds: int) -> Tensor:
    """The learning switch of a batch of ``seeds``: the first half basic (0, reflex learning off,
    eqs 11-12 idle), the second half learning (1)."""
    half = seeds // 2
    return torch.tensor([0.0] * half + [1.0] * half, dtype=torch.float64)


def robot_config(tau: float, preset: str = "working", **changes) -> PaperConfig:
    """The mass-spring's neural parameters (the readings of ``preset``, a name of
    :data:`~neurobody.architectures.paper.PRESETS`) on the robot's time scale, with the speed
    performance of eqs (24)-(25): ``PRESETS[preset](performance="speed", tau=tau, period=8.1128
    tau, ...)``; the T-based constants follow it (tau_h = tau_E = 5T, tau_d = 25T, tau_mu =
    tau_eta = T)."""
    return PRESETS[preset](performance="speed", tau=tau, period=PERIOD * tau, **changes)


def open_loop_config(tau: float, preset: str = "working", **changes) -> PaperConfig:
    """:func:`robot_config` with the CPGs open loop: their sensory input cut (``hold_pattern``, eq
    4's SAM input disconnected), mu held at 0 (eq 8's stable z, no bifurcation) and no reflex
    learning, so the CPGs keep their initial phases (section 4.4's fixation)."""
    return robot_config(tau, preset, fixed_mu=0.0, learning=0.0, hold_pattern=True, **changes)


def calibrate(robot: Robot, tau: float, control_steps: int) -> dict:
    """The hand-set gait's speed (m/s) and straightness: :attr:`Robot.gait_phases` held
    (section 4.4's fixation: the CPGs' sensory input cut, mu = 0, no learning) for
    :data:`CALIBRATION_PERIODS` periods, measured after :data:`CALIBRATION_TRANSIENT`."""
    body = robot.make_body(1)
    config = open_loop_config(tau)
    phases = torch.tensor([robot.gait_phases], dtype=torch.float64)
    circuit = paper_circuit(HeldBody.like(body), config, initial_phase=phases)
    sim = Simulator(
        circuit, config.dt, record=["body.com_pos"], every=control_steps, control_steps=control_steps, body=body
    )
    period = config.period
    run = sim.run(circuit.initial_state(1), CALIBRATION_PERIODS * period, progress=False)
    t = run.records["time"][0].numpy()
    keep = t >= CALIBRATION_TRANSIENT * period
    metrics = path_metrics(t[keep], run.records["body", "com_pos"][0, keep, :2].numpy(), period)
    return {"gait": robot.gait, "speed_m_per_s": metrics.speed, "straightness": metrics.straightness}


def calibrated_scale(
    robot: Robot, tau: float, control_steps: int, speed_scale: float | None = None
) -> tuple[float, dict | None]:
    """The performance scale E per m/s: ``speed_scale`` when given, else ``1 / v_gait``, the speed
    of the robot's hand-set gait (:func:`calibrate`), so that a behaviour as good as the hand-set
    gait scores E = 1; and the calibration (``None`` when the scale was given)."""
    gait = None if speed_scale else calibrate(robot, tau, control_steps)
    return speed_scale or 1.0 / gait["speed_m_per_s"], gait


def setup_exploration(robot: Robot, settings: RobotSettings) -> ExplorationSetup:
    """The time scale (``settings.tau`` or the robot's), the performance scale
    (:func:`calibrated_scale`) and the neural parameters of an exploration of ``robot``, its
    batch half basic, half learning."""
    s = settings
    tau = robot.time_constant(s.tau)
    scale, gait = calibrated_scale(robot, tau, s.control_steps, s.speed_scale)
    learning = learning_split(s.seeds)
    config = robot_config(tau, s.preset, speed_scale=scale, learning=learning, stroke_filter=s.stroke_filter)
    return ExplorationSetup(tau=tau, speed_scale=scale, gait=gait, learning=learning, config=config)


class Tracer(ExternalBody):
    """A body that delegates to a :class:`MujocoBody` and, after every control step, keeps one
    element's site positions and joint angles and (as ``render`` says) renders its frames with
    the recent site trails (Figures 13 and 16)."""

    def __init__(self, body: MujocoBody, index: int, robot: Robot, joints: Sequence[str], render: Frames | None):
        self.body, self.index, self.robot, self.joints = body, index, robot, list(joints)
        self.n_muscles, self.com_dim, self.batch_size = body.n_muscles, body.com_dim, body.batch_size
        self.physics_dt = body.physics_dt
        self.render = render
        self.render_error: str | None = None
        self.times: list[float] = []
        self.site_log: list[np.ndarray] = []
        self.joint_log: list[np.ndarray] = []
        self.frames: list[np.ndarray] = []
        self.frame_times: list[float] = []
        self._log()

    def _log(self) -> None:
        self.times.append(self.body.time)
        self.site_log.append(self.body.site_positions(self.robot.sites)[self.index])
        self.joint_log.append(self.body.joint_positions(self.joints)[self.index])

    def reset(self) -> None:
        raise RuntimeError("a replay continues from a checkpoint; it is never reset")

    def observe(self) -> dict[str, Tensor]:
        return self.body.observe()

    def advance(self, command: Tensor, duration: float) -> None:
        self.body.advance(command, duration)
        self._log()
        r = self.render
        if r is None or self.render_error or self.times[-1] < r.start - 1e-9 or (len(self.times) - 1) % r.every:
            return
        recent = np.array(self.site_log[-r.trail :])
        try:
            frame = self.body.render(
                self.index,
                r.width,
                r.height,
                camera=self.robot.camera,
                trails=[recent[:, s] for s in range(recent.shape[1])],
                trail_colours=trail_colours(recent.shape[1]),
                effects=False,
            )
        except RuntimeError as err:  # no GL backend: keep the traces, skip the frames
            self.render_error = str(err)
            return
        self.frames.append(frame)
        self.frame_times.append(self.times[-1])


def explore(
    robot: Robot,
    settings: RobotSettings,
    config: PaperConfig,
    folder: Path | None = None,
    between: Callable[[TensorDict], TensorDict] | None = None,
) -> tuple[Context, TensorDict, list[Checkpoint]]:
    """Run the exploration in checkpointed segments; return the context, records and checkpoints.

    With ``folder`` each segment streams to a run folder of its own there (its checkpoints hold
    the MuJoCo state of every copy), and segments found there are taken as they are: a complete
    one is loaded (the body put in its final state), an incomplete one resumed
    (:meth:`~neurobody.simulator.Simulator.resume`), so a killed study goes on where it stopped,
    bit for bit.

    With ``between``, the state after each segment but the last is replaced by ``between(state)``
    before the next (e.g. the island model's migration, :mod:`neurobody.experiments.darwinian`)."""
    batch = settings.seeds
    phases = seeded_phases(settings.seed, batch, len(robot.gait_phases))
    body = robot.make_body(batch)
    circuit = paper_circuit(HeldBody.like(body), config, initial_phase=phases)
    dt, every = config.dt, settings.every
    segment = max(every, round(settings.checkpoint / dt) // every * every)
    total = round(settings.duration / dt) // every * every
    sim = Simulator(
        circuit,
        dt,
        record=EXPLORATION_KEYS,
        every=every,
        control_steps=settings.control_steps,
        body=body,
        progress=False,
        stepping=settings.stepping,
    )
    state = circuit.initial_state(batch)
    checkpoints = [Checkpoint(0, state.clone(), body.get_state())]
    pieces, done = [], 0
    start = time.perf_counter()
    with tqdm(total=round(total * dt, 6), unit="sim s", desc=f"{robot.name} exploration, {batch} systems") as bar:
        while done < total:
            n = min(segment, total - done)
            out = None if folder is None else folder / f"segment_{len(pieces):05d}"
            run = _segment(sim, state, n * dt, done * dt, out)
            pieces.append(run.records if not pieces else run.records[:, 1:])
            state, done = run.state, done + n
            if between is not None and done < total:
                state = between(state)
            checkpoints.append(Checkpoint(done, state.clone(), body.get_state()))
            bar.update(round(n * dt, 6))
    wall = time.perf_counter() - start
    records = torch.cat(pieces, dim=1)
    return Context(body, circuit, wall, run.meta["scheme"]), records, checkpoints


def _segment(sim: Simulator, state: TensorDict, duration: float, t0: float, out: Path | None) -> Run:
    """One segment of an exploration from ``state`` at ``t0``, streamed to ``out`` if given, where
    a complete run of it is loaded and an incomplete one resumed."""
    if out is None:
        return sim.run(state, duration, t0=t0, progress=False)
    if (out / "meta.json").is_file():
        saved = Run.load(out)
        if saved.complete:
            sim.body.set_state(saved.body_state.numpy())
            return saved
        return sim.resume(out, progress=False)
    if out.exists():
        shutil.rmtree(out)  # killed before its first checkpoint: nothing of it was kept
    return sim.run(state, duration, t0=t0, out_dir=out, progress=False)


def save_records(records: TensorDict, folder: Path) -> TensorDict:
    """``records`` memory-mapped into ``folder`` (replacing what a killed study left there)."""
    if folder.exists():
        shutil.rmtree(folder)
    return records.memmap(prefix=str(folder))


def run_exploration(
    robot: Robot, settings: RobotSettings, config: PaperConfig, out: Path
) -> tuple[Context, TensorDict, list[Checkpoint]]:
    """:func:`explore` streamed to ``out / "exploration" / "segments"`` (where a killed study's
    segments are found again), its records saved to ``out / "exploration" / "records"``."""
    context, records, checkpoints = explore(robot, settings, config, out / "exploration" / "segments")
    return context, save_records(records, out / "exploration" / "records"), checkpoints


def close_exploration(context: Context, out: Path) -> None:
    """The body closed and the segments of :func:`run_exploration` removed (in the records now;
    they were kept only to resume)."""
    context.body.close()
    shutil.rmtree(out / "exploration" / "segments")


def frames_to_render(settings: RobotSettings, config: PaperConfig) -> Frames | None:
    """The frames of a replay (``None`` without ``settings.video``), with trails of
    :data:`TRAIL_PERIODS` CPG periods."""
    s = settings
    if not s.video:
        return None
    trail = max(1, round(TRAIL_PERIODS * config.period / (config.dt * s.control_steps)))
    return Frames(*s.video_size, s.frame_every, trail)


def save_video(path: Path, frames: Sequence[np.ndarray], control_step: float, frame_every: int) -> str | None:
    """``frames`` (one every ``frame_every`` control steps of ``control_step`` s) written to the
    MP4 ``path`` in real time; its file name (``None``: no frame, nothing written)."""
    if not frames:
        return None
    return write_video(path, list(frames), fps=1.0 / (control_step * frame_every)).name


def one_thread() -> None:
    """One intra-op thread for torch: its OpenMP workers otherwise spin against MuJoCo's batch
    threads (and the physics of a TorchRL body)."""
    torch.set_num_threads(1)


def replay(
    robot: Robot,
    settings: RobotSettings,
    config: PaperConfig,
    context: Context,
    records: TensorDict,
    checkpoints: list[Checkpoint],
    behaviour: Behaviour,
    render: Frames | None,
) -> Replay:
    """Run the batch again from the last checkpoint before ``behaviour``'s window of
    ``settings.window`` s, with every control step recorded and the chosen system traced (and
    rendered as ``render`` says)."""
    dt, cs = config.dt, settings.control_steps
    end = round(behaviour.time / dt)
    first = max(0, end - round(settings.window / dt)) // cs * cs
    ckpt = max((c for c in checkpoints if c.step <= first), key=lambda c: c.step)
    body = context.body
    body.set_state(ckpt.physics)
    joints = [p.joint for p in body.muscle_map]
    if render is not None:
        render = replace(render, start=first * dt)
    tracer = Tracer(body, behaviour.system, robot, joints + list(robot.second_joints), render)
    sim = Simulator(
        context.circuit,
        dt,
        record=REPLAY_KEYS,
        every=cs,
        control_steps=cs,
        body=tracer,
        stepping=settings.stepping,
    )
    run = sim.run(ckpt.state, (end - ckpt.step) * dt, t0=ckpt.step * dt)
    # the replay must retrace the exploration: compare E at the exploration's samples
    stride = settings.every // cs
    main = records["performance", "E"][:, ckpt.step // settings.every : end // settings.every + 1]
    again = run.records["performance", "E"][:, ::stride][:, : main.shape[1]]
    keep = slice((first - ckpt.step) // cs, None)
    b = behaviour.system
    return Replay(
        time=run.records["time"][b, keep].numpy(),
        com=run.records["body", "com_pos"][b, keep].numpy(),
        cpg_x=run.records["cpg", "x"][b, keep].numpy(),
        ib=run.records["body", "ib"][b, keep].numpy(),
        sites=np.array(tracer.site_log)[keep],
        joints=np.array(tracer.joint_log)[keep, : len(joints)],
        second=np.array(tracer.joint_log)[keep, len(joints) :],
        joint_names=joints,
        frames=tracer.frames,
        frame_times=tracer.frame_times,
        render_error=tracer.render_error,
        deviation=float((main - again).abs().max()),
    )
