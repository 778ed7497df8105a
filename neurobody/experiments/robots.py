"""Exploration with and without reflex learning on a MuJoCo robot (Shim & Husbands 2015, sections
4.5-4.6, Figures 11-16): the swimmer (:data:`SWIMMER`), the quadruped (:data:`QUADRUPED`) or any
:class:`Robot`.

One batch of systems, the first half with reflex learning off (the basic system), the second
half with it on, each from its own seed (random initial CPG phases), runs the paper's
architecture (Figure 1) around the robot with the performance of eqs (24)-(25), the magnitude of
the low-passed centre-of-mass velocity. Every neural parameter is the mass-spring's
(:class:`~neurobody.architectures.PaperConfig`'s defaults) except the time scale: the CPG time
constant ``tau`` is the robot's (the paper's tau = 1 gives T = 8.1 s, slow for these robots) and
the T-based constants follow it (``period = 8.1128 tau``: tau_h = tau_E = 5T, tau_d = 25T,
tau_mu = tau_eta = T).

Performance scale: E = speed_scale * ||v_bar||, with ``speed_scale = 1 / v_gait``, the speed of
the robot's hand-set gait (its CPGs held at a chosen phase pattern, hold_pattern = True, mu = 0,
no learning, section 4.4's fixation) measured at the start of every run; a behaviour as good as
the hand-set gait scores E = 1, as the paper's high performers score near 1 (E = 0.81 for
Figure 13).

The exploration runs in segments of ``checkpoint`` seconds; after each segment the neural state
and the physics state (:meth:`~bodies.mujoco_body.MujocoBody.get_state`) are kept, so that the
best and a medium behaviour can be replayed exactly afterwards: the batch is put back at the last
checkpoint before the stretch and run again with dense records, the chosen system's fin-tip or
foot positions traced and its frames rendered (the replay's E equals the exploration's at every
common sample: ``replay_max_abs_E_difference`` in the result).

:func:`explore_robot` writes ``exploration/records`` (the exploration's samples as a
memory-mapped TensorDict) and ``best_behaviour.mp4``; :func:`plot_robot_figures` writes
``time_courses.png`` (E, E_d and mu of every system), ``fig11_limb_phases.png`` (limb phase
differences at each stabilisation coloured by performance, visit count and duration per
performance bin, basic against learning), ``fig12_visits.png`` (the highest performance of each
visit over time; the visited phases superposed), the snapshot figure (``fig13_best_snapshots.png``,
Figure 16's for the quadruped: the best behaviour's snapshots with trails and its top view) and
``fig15_oscillations.png`` (joint angles, fin angles or muscle tensions and CPG outputs of a high
and a medium performer).

Over the seeds (``docs/robots_at_scale.md``): the summary's ``seed_statistics`` holds Figure 11's
histograms with 95% bootstrap intervals over systems and the claim of sections 4.5-4.6 (learning
finds E > 0.6 more often) measured, basic against learning, with a permutation test; ``stall``
diagnoses what holds a system between the stable regime and exploration (the ripple of E per
stroke, E against E_d, the time mu spends in each regime).
``fig11_histograms_ci.png`` and ``stall.png`` draw them; ``--analyse RUN`` computes them again
from a finished run's records. ``--stroke-filter PERIODS`` low-passes E a second time before eqs
(9)-(10) (:attr:`~neurobody.architectures.PaperConfig.stroke_filter`, an addition).

A study survives being killed: the exploration streams in segments of ``--checkpoint`` seconds,
each a run folder whose checkpoints hold every copy's MuJoCo state with the neural state, and
``--resume RUN`` goes on with the options RUN was started with (saved in ``arguments.json``),
loading the complete segments and resuming the incomplete one, to the numbers of a study never
interrupted (the damage and evolve recipes too).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

os.environ.setdefault("MUJOCO_GL", "egl")  # offscreen rendering; before mujoco is first imported

import numpy as np  # noqa: E402
import torch  # noqa: E402
from tensordict import TensorDict  # noqa: E402
from torch import Tensor  # noqa: E402
from tqdm.auto import tqdm  # noqa: E402

from bodies.mujoco_body import MujocoBody, write_video  # noqa: E402
from bodies.quadruped import LEGS, quadruped_body  # noqa: E402
from bodies.swimmer import swimmer_body  # noqa: E402

from ..analysis.locomotion import (  # noqa: E402
    LimbVisit,
    limb_phases,
    limb_visits,
    path_metrics,
    performance_bins,
    seed_statistics,
    stall_diagnosis,
)
from ..analysis.plotting_locomotion import (  # noqa: E402
    ExplorationGroup,
    Oscillations,
    plot_histogram_intervals,
    plot_limb_phase_exploration,
    plot_oscillations,
    plot_snapshots,
    plot_stall,
    plot_time_courses,
    plot_visit_performance,
)
from ..architectures import PaperConfig, paper_circuit  # noqa: E402
from ..architectures.paper import PRESETS  # noqa: E402
from ..blocks.constants import EPS_STABLE, PERIOD  # noqa: E402
from ..body import ExternalBody, HeldBody  # noqa: E402
from ..recording import Run  # noqa: E402
from ..simulator import Simulator  # noqa: E402
from .results import Result, strict_json, unsaved  # noqa: E402
from .runs import new_study, parse_resumable  # noqa: E402

__all__ = [
    "QUADRUPED",
    "SWIMMER",
    "Robot",
    "RobotExploration",
    "RobotSettings",
    "analyse_run",
    "calibrate",
    "explore_robot",
    "pair_phases",
    "plot_robot_figures",
    "robot_config",
    "robot_main",
    "robot_parser",
    "robot_settings",
    "statistics_lines",
    "statistics_tables",
    "trot_phases",
]

#: What the exploration records (every ``--every`` neural steps) and what a replay records (every
#: control step).
EXPLORATION_KEYS = ("performance.E", "controller.mu", "controller.E_d", "phase.phi", "body.com_pos")
REPLAY_KEYS = ("performance.E", "controller.mu", "cpg.x", "body.ib", "body.com_pos")
#: The hand-set gait's calibration run, in CPG periods, and the transient it leaves out.
CALIBRATION_PERIODS, CALIBRATION_TRANSIENT = 12, 4
#: Trails drawn on a frame cover this many CPG periods.
TRAIL_PERIODS = 1.5
TRAIL_COLOURS = ((0.9, 0.1, 0.1, 1), (0.1, 0.6, 0.1, 1), (0.1, 0.2, 0.9, 1), (0.8, 0.5, 0.0, 1))


#: Simulator(compile=...) of each stepping mode
_COMPILE = {"fused": "fused", "eager": False, "compile": True}


@dataclass(frozen=True)
class Robot:
    """What a recipe needs to know about its robot.

    Attributes:
        name: e.g. ``"swimmer"``.
        make_body: ``make_body(batch)`` -> a :class:`~bodies.mujoco_body.MujocoBody`.
        limb_names: the limbs, in order (Figure 11's limbs 1, 2, 3, ...).
        limb_muscles: each limb's first muscle; its CPG gives the limb's phase.
        gait_phases: the hand-set gait's CPG phases, one per muscle (rad).
        gait: a description of the hand-set gait.
        sites: the sites whose trails Figures 13 and 16 draw (fin tips, feet).
        second_joints: the passive joints of Figure 15's second panel (the fins); empty: that
            panel shows the muscle tensions (the body's Ib signal, Figure 16).
        camera: the camera the frames are rendered from.
        tau: the default CPG time constant (s).
        snapshot_figure: the file name of the snapshot figure.
    """

    name: str
    make_body: Callable[[int], MujocoBody]
    limb_names: tuple[str, ...]
    limb_muscles: tuple[int, ...]
    gait_phases: tuple[float, ...]
    gait: str
    sites: tuple[str, ...]
    second_joints: tuple[str, ...]
    camera: str
    tau: float
    snapshot_figure: str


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
        stepping: the neural steps: ``"fused"`` into one C++ loop (seconds to compile),
            ``"eager"``, or ``"compile"`` (torch.compile).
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
        if self.stepping not in _COMPILE:
            raise ValueError(f"stepping must be one of {', '.join(_COMPILE)}, got {self.stepping!r}")
        if self.seeds < 2 or self.seeds % 2:
            raise ValueError("seeds must be an even number >= 2 (half basic, half learning)")
        if self.every % self.control_steps:
            raise ValueError("every must be a multiple of control_steps")
        if self.stroke_filter is not None and not self.stroke_filter > 0:
            raise ValueError(f"stroke_filter must be > 0 periods (or None), got {self.stroke_filter}")


@dataclass
class _Checkpoint:
    step: int
    state: TensorDict
    physics: np.ndarray


@dataclass(frozen=True)
class _Frames:
    """What to render: frames ``width`` x ``height`` every ``every`` control steps from ``start``
    (s) on, each with the last ``trail`` control steps of site positions drawn."""

    width: int
    height: int
    every: int
    trail: int
    start: float = 0.0


@dataclass(frozen=True)
class _Behaviour:
    """A moment of one system to replay: its highest performance in a visit (or overall)."""

    system: int
    time: float
    e: float
    visit: LimbVisit | None


def pair_phases(pair_phase: Sequence[float]) -> tuple[float, ...]:
    """CPG phases of antagonistic pairs: each pair's flexor at ``pair_phase[i]``, its extensor in
    antiphase (muscles ``2i`` and ``2i + 1`` of :class:`~bodies.mujoco_body.MuscleMap`)."""
    return tuple(float(p + k * math.pi) for p in pair_phase for k in (0, 1))


def robot_config(tau: float, preset: str = "working", **changes) -> PaperConfig:
    """The mass-spring's neural parameters (the readings of ``preset``, a name of
    :data:`~neurobody.architectures.paper.PRESETS`) on the robot's time scale, with the speed
    performance of eqs (24)-(25): ``PRESETS[preset](performance="speed", tau=tau, period=8.1128
    tau, ...)``."""
    return PRESETS[preset](performance="speed", tau=tau, period=PERIOD * tau, **changes)


def calibrate(robot: Robot, tau: float, control_steps: int) -> dict:
    """The hand-set gait's speed (m/s) and straightness: :attr:`Robot.gait_phases` held
    (section 4.4's fixation: the CPGs' sensory input cut, mu = 0, no learning) for
    :data:`CALIBRATION_PERIODS` periods, measured after :data:`CALIBRATION_TRANSIENT`."""
    body = robot.make_body(1)
    config = robot_config(tau, fixed_mu=0.0, learning=0.0, hold_pattern=True)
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


class _Tracer(ExternalBody):
    """A body that delegates to a :class:`MujocoBody` and, after every control step, keeps one
    element's site positions and joint angles and (as ``render`` says) renders its frames with
    the recent site trails (Figures 13 and 16)."""

    def __init__(self, body: MujocoBody, index: int, robot: Robot, joints: Sequence[str], render: _Frames | None):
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
                self.robot.camera,
                trails=[recent[:, s] for s in range(recent.shape[1])],
                trail_colours=[TRAIL_COLOURS[s % len(TRAIL_COLOURS)] for s in range(recent.shape[1])],
                effects=False,
            )
        except RuntimeError as err:  # no GL backend: keep the traces, skip the frames
            self.render_error = str(err)
            return
        self.frames.append(frame)
        self.frame_times.append(self.times[-1])


def _explore(
    robot: Robot, settings: RobotSettings, config: PaperConfig, folder: Path | None = None
) -> tuple[dict, TensorDict, list]:
    """Run the exploration in checkpointed segments; return the context, records and checkpoints.

    With ``folder`` each segment streams to a run folder of its own there (its checkpoints hold
    the MuJoCo state of every copy), and segments found there are taken as they are: a complete
    one is loaded (the body put in its final state), an incomplete one resumed
    (:meth:`~neurobody.simulator.Simulator.resume`), so a killed study goes on where it stopped,
    bit for bit."""
    batch, n = settings.seeds, len(robot.gait_phases)
    phases = torch.stack(
        [
            math.pi
            * (2 * torch.rand(n, generator=torch.Generator().manual_seed(settings.seed + b), dtype=torch.float64) - 1)
            for b in range(batch)
        ]
    )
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
        compile=_COMPILE[settings.stepping],
    )
    state = circuit.initial_state(batch)
    checkpoints = [_Checkpoint(0, state.clone(), body.get_state())]
    pieces, done = [], 0
    start = time.perf_counter()
    with tqdm(total=round(total * dt, 6), unit="sim s", desc=f"{robot.name} exploration, {batch} systems") as bar:
        while done < total:
            n = min(segment, total - done)
            out = None if folder is None else folder / f"segment_{len(pieces):05d}"
            run = _segment(sim, state, n * dt, done * dt, out)
            pieces.append(run.records if not pieces else run.records[:, 1:])
            state, done = run.state, done + n
            checkpoints.append(_Checkpoint(done, state.clone(), body.get_state()))
            bar.update(round(n * dt, 6))
    wall = time.perf_counter() - start
    records = torch.cat(pieces, dim=1)
    context = {"body": body, "circuit": circuit, "wall_s": wall, "scheme": run.meta["scheme"]}
    return context, records, checkpoints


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


def _visits(robot: Robot, records: TensorDict, period: float, eps: float = EPS_STABLE) -> list[list[LimbVisit]]:
    """Each system's visits (``mu < eps``) of at least one CPG period (a shorter one has not held
    a pattern)."""
    limbs = limb_phases(records["phase", "phi"], robot.limb_muscles)
    out = []
    for b in range(records.batch_size[0]):
        found = limb_visits(
            records["time"][b], records["controller", "mu"][b], records["performance", "E"][b], limbs[b], eps, system=b
        )
        out.append([v for v in found if v.duration >= period])
    return out


def _choose(visits: list[list[LimbVisit]], records: TensorDict) -> tuple[_Behaviour, _Behaviour]:
    """The best behaviour (the highest E of any visit) and a medium one (a visit whose highest E
    is nearest half of that, from another system where there is one); without visits, the
    highest E of each system's record instead."""
    flat = [v for vs in visits for v in vs]
    if flat:
        candidates = [_Behaviour(v.system, v.time_at_max, v.max_e, v) for v in flat]
    else:
        e = records["performance", "E"][..., 0]
        k = e.argmax(dim=1)
        candidates = [
            _Behaviour(b, float(records["time"][b, k[b]]), float(e[b, k[b]]), None) for b in range(e.shape[0])
        ]
    best = max(candidates, key=lambda c: c.e)
    others = [c for c in candidates if c.system != best.system] or [c for c in candidates if c is not best] or [best]
    medium = min(others, key=lambda c: abs(c.e - best.e / 2))
    return best, medium


def _replay(
    robot: Robot,
    settings: RobotSettings,
    config: PaperConfig,
    context: dict,
    records: TensorDict,
    checkpoints: list,
    behaviour: _Behaviour,
    render: _Frames | None,
) -> dict:
    """Run the batch again from the last checkpoint before ``behaviour``'s window, with every
    control step recorded and the chosen system traced (and rendered)."""
    dt, cs = config.dt, settings.control_steps
    end = round(behaviour.time / dt)
    first = max(0, end - round(settings.window / dt)) // cs * cs
    ckpt = max((c for c in checkpoints if c.step <= first), key=lambda c: c.step)
    body: MujocoBody = context["body"]
    body.set_state(ckpt.physics)
    joints = [p.joint for p in body.muscle_map]
    if render is not None:
        render = replace(render, start=first * dt)
    tracer = _Tracer(body, behaviour.system, robot, joints + list(robot.second_joints), render)
    sim = Simulator(
        context["circuit"],
        dt,
        record=REPLAY_KEYS,
        every=cs,
        control_steps=cs,
        body=tracer,
        compile=_COMPILE[settings.stepping],
    )
    run = sim.run(ckpt.state, (end - ckpt.step) * dt, t0=ckpt.step * dt)
    # the replay must retrace the exploration: compare E at the exploration's samples
    stride = settings.every // cs
    main = records["performance", "E"][:, ckpt.step // settings.every : end // settings.every + 1]
    again = run.records["performance", "E"][:, ::stride][:, : main.shape[1]]
    deviation = float((main - again).abs().max())
    keep = slice((first - ckpt.step) // cs, None)
    b = behaviour.system
    return {
        "time": run.records["time"][b, keep].numpy(),
        "com": run.records["body", "com_pos"][b, keep].numpy(),
        "cpg_x": run.records["cpg", "x"][b, keep].numpy(),
        "ib": run.records["body", "ib"][b, keep].numpy(),
        "sites": np.array(tracer.site_log)[keep],
        "joints": np.array(tracer.joint_log)[keep, : len(joints)],
        "second": np.array(tracer.joint_log)[keep, len(joints) :],
        "joint_names": joints,
        "frames": tracer.frames,
        "frame_times": tracer.frame_times,
        "render_error": tracer.render_error,
        "deviation": deviation,
    }


def _oscillations(robot: Robot, muscle_names: list[str], label: str, replay: dict, period: float) -> Oscillations:
    """Figure 15's signals over the last three periods of a replay."""
    t = replay["time"]
    keep = t >= t[-1] - 3 * period
    if robot.second_joints:
        second, names, what = replay["second"], list(robot.second_joints), "passive fin angle (rad)"
    else:
        second, names, what = replay["ib"], muscle_names, "muscle tension S^Ib (eq 4)"
    return Oscillations(
        label=label,
        time=t[keep],
        joints=replay["joints"][keep],
        joint_names=replay["joint_names"],
        second=second[keep],
        second_names=names,
        second_label=what,
        cpg_x=replay["cpg_x"][keep],
    )


def _group(label: str, members: Sequence[int], visits, records: TensorDict, robot: Robot) -> ExplorationGroup:
    """Figure 11's data for some systems: their visits, and the limb phases and E of the samples
    inside those visits (at most about 20000, evenly thinned)."""
    chosen = [v for b in members for v in visits[b]]
    limbs = limb_phases(records["phase", "phi"], robot.limb_muscles)
    e = records["performance", "E"][..., 0]
    spans = [(v.system, slice(v.start_index, v.stop_index)) for v in chosen]
    points = torch.cat([limbs[b, s] for b, s in spans]) if spans else torch.zeros(0, limbs.shape[-1])
    values = torch.cat([e[b, s] for b, s in spans]) if spans else torch.zeros(0)
    thin = max(1, len(values) // 20000)
    return ExplorationGroup(label, chosen, points[::thin].numpy(), values[::thin].numpy())


def _behaviour_summary(behaviour: _Behaviour, replay: dict, records: TensorDict, period: float, learning) -> dict:
    window = path_metrics(replay["time"], replay["com"][:, :2], period)
    out = {
        "system": behaviour.system,
        "learning": bool(learning[behaviour.system] > 0),
        "E": behaviour.e,
        "time_s": behaviour.time,
        "in_stable_regime": behaviour.visit is not None,
        "window_s": [float(replay["time"][0]), float(replay["time"][-1])],
        "window_path": asdict(window),
        "replay_max_abs_E_difference": replay["deviation"],
    }
    if behaviour.visit is not None:
        v = behaviour.visit
        t = records["time"][v.system, v.start_index : v.stop_index].numpy()
        com = records["body", "com_pos"][v.system, v.start_index : v.stop_index, :2].numpy()
        visit = {k: getattr(v, k) for k in ("start", "duration", "max_e", "mean_e", "phi_at_max", "open")}
        out["visit"] = visit | {"path": asdict(path_metrics(t, com, period)) if len(t) > 1 else None}
    return out


@dataclass
class RobotExploration(Result):
    """A robot exploration's result (``summary.json`` of the robot recipes): the best performance
    of each kind, visit counts, the best and a medium behaviour (with their replay's deviation
    from the exploration), the time scale, the co-simulation scheme, wall times. ``figures`` (not
    saved) holds what :func:`plot_robot_figures` draws."""

    robot: str
    limbs: dict[str, int]
    simulated_time_s: float
    seeds: dict[str, list[int]]
    best_E_in_a_visit: dict[str, float | None]
    best_E_at_any_time: dict[str, float]
    visits: dict[str, int]
    best_behaviour: dict[str, Any]
    medium_behaviour: dict[str, Any]
    speed_scale: float
    hand_set_gait: dict[str, Any] | None
    tau: float
    period_T_s: float
    dt: float
    control_step_s: float
    physics_dt: float
    scheme: str
    min_visit_duration_s: float
    video: str | None
    render_error: str | None
    exploration_wall_s: float
    total_wall_s: float
    config: dict[str, Any]
    settings: dict[str, Any]
    #: :func:`~neurobody.analysis.locomotion.seed_statistics`: Figure 11's histograms with
    #: intervals over systems, and E > 0.6 basic against learning
    seed_statistics: dict[str, Any]
    #: :func:`~neurobody.analysis.locomotion.stall_diagnosis` of each kind of system
    stall: dict[str, Any]
    figures: dict[str, Any] | None = unsaved()


def _kinds(seeds: int) -> list[tuple[str, range]]:
    """The kinds of system of a batch of ``seeds``: the first half basic, the second learning."""
    half = seeds // 2
    return [("basic", range(half)), ("learning", range(half, seeds))]


def _statistics(
    records: TensorDict, visits: list[list[LimbVisit]], period: float, eps: float = EPS_STABLE
) -> tuple[dict, dict]:
    """:func:`seed_statistics` and each kind's :func:`stall_diagnosis` of an exploration."""
    kinds = _kinds(records.batch_size[0])
    e = records["performance", "E"][..., 0].numpy()
    statistics = seed_statistics(visits, e, kinds, performance_bins([v for vs in visits for v in vs]))
    t, e_d, mu = records["time"][0].numpy(), records["controller", "E_d"].numpy(), records["controller", "mu"].numpy()
    # the first 5 periods (E's build-up) left out, or fewer in a record too short to keep one
    transient = min(5.0, max(0.0, (t[-1] - t[0]) / period - 1.0))
    stall = {
        label: stall_diagnosis(t, e[m], e_d[m, ..., 0], mu[m, ..., 0], period, eps=eps, transient=transient)
        for label, m in kinds
    }
    return statistics, stall


def _plot_statistics(records: TensorDict, statistics: dict, period: float, out: Path, tag: str) -> None:
    """``fig11_histograms_ci.png`` (:func:`plot_histogram_intervals`) and ``stall.png``
    (:func:`plot_stall` over ten periods from the middle of the run)."""
    plot_histogram_intervals(statistics, out / "fig11_histograms_ci.png", title=f"Figure 11 over seeds: {tag}")
    t = records["time"][0].numpy()
    middle = 0.5 * (t[0] + t[-1])
    plot_stall(
        t,
        records["performance", "E"].numpy(),
        records["controller", "E_d"].numpy(),
        records["controller", "mu"].numpy(),
        _kinds(records.batch_size[0]),
        (middle, middle + 10 * period),
        out / "stall.png",
        title=f"E, E_d and μ close up: {tag}",
    )


def statistics_lines(statistics: dict, stall: dict) -> list[str]:
    """The printed summary of :func:`_statistics`: each E > 0.6 measure basic against learning
    with its 95% interval and p-value, and each kind's stall diagnosis."""
    high = statistics["high_E"]
    lines = []
    for name, c in high.items():
        if name == "threshold":
            continue
        a, b, d = c["basic"], c["learning"], c["difference"]
        lines.append(
            f"  E > {high['threshold']:g}, {name}: basic {a['value']:.3g} [{a['low']:.3g}, {a['high']:.3g}], "
            f"learning {b['value']:.3g} [{b['low']:.3g}, {b['high']:.3g}], difference {d['value']:.3g} "
            f"[{d['low']:.3g}, {d['high']:.3g}], permutation p = {c['p_value']:.3g}"
        )
    for label, s in stall.items():
        f = s["mu_fraction"]
        lines.append(
            f"  stall, {label}: ripple +-{s['ripple']['median']:.3f} (median per period), E/E_d median "
            f"{s['E_over_Ed']['median']:.3f}, E_d / peak E {s['Ed_over_peak_E']['median']:.3f}; time stable "
            f"{f['stable']:.3f}, in {s['band'][0]:g} <= mu < {s['band'][1]:g} {f['stall_band']:.3f}, "
            f"exploring {f['exploring']:.3f}"
        )
    return lines


def statistics_tables(statistics: dict, stall: dict) -> str:
    """:func:`statistics_lines` as Markdown tables (what ``statistics.md`` holds): the E > 0.6
    measures, Figure 11's histograms with their 95% intervals, and the stall diagnosis."""

    def cell(c: dict) -> str:
        return f"{c['value']:.3g} [{c['low']:.3g}, {c['high']:.3g}]"

    high = statistics["high_E"]
    out = [f"| E > {high['threshold']:g} | basic | learning | learning - basic | p |", "|---|---|---|---|---|"]
    for name, c in high.items():
        if name != "threshold":
            cells = [cell(c["basic"]), cell(c["learning"]), cell(c["difference"]), f"{c['p_value']:.3g}"]
            out.append(f"| {name} | " + " | ".join(cells) + " |")
    bins = statistics["bins"][:-1]
    kinds = list(statistics["histograms"])
    out += ["", "| visits per bin of max E | " + " | ".join(f"{b:.1f}" for b in bins) + " |"]
    out.append("|---|" + "---|" * len(bins))
    for what, label in (("counts", ""), ("durations_s", ", duration (s)")):
        for kind in kinds:
            h = statistics["histograms"][kind][what]
            cells = [f"{v:.0f} [{lo:.0f}, {hi:.0f}]" for v, lo, hi in zip(h["value"], h["low"], h["high"], strict=True)]
            out.append(f"| {kind}{label} | " + " | ".join(cells) + " |")
    eps, band = next(iter(stall.values()))["band"] if stall else (0.001, 0.05)
    out += [
        "",
        f"| stall | ripple (median, p10-p90) | E/E_d median | time E >= E_d | E_d / peak E | mu < {eps:.3g} |"
        f" {eps:.3g} <= mu < {band:g} | mu >= {band:g} |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for kind, d in stall.items():
        r, f = d["ripple"], d["mu_fraction"]
        out.append(
            f"| {kind} | +-{r['median']:.3f} ({r['p10']:.3f}-{r['p90']:.3f}) | {d['E_over_Ed']['median']:.3f} |"
            f" {d['E_over_Ed']['fraction_at_or_above_1']:.3f} | {d['Ed_over_peak_E']['median']:.3f} |"
            f" {f['stable']:.3f} | {f['stall_band']:.3f} | {f['exploring']:.3f} |"
        )
    return "\n".join(out) + "\n"


def explore_robot(robot: Robot, settings: RobotSettings, out: Path) -> RobotExploration:
    """The exploration of ``robot`` with and without reflex learning, its visits, and replays of
    the best and a medium behaviour; writes ``out / "exploration" / "records"`` and (with
    ``settings.video`` and a GL backend) ``out / "best_behaviour.mp4"``. The exploration streams
    to ``out / "exploration" / "segments"`` (removed at the end), so that a study killed part way
    and called again on ``out`` goes on where it stopped, with the same numbers."""
    s, out = settings, Path(out)
    tau = s.tau if s.tau is not None else robot.tau
    started = time.perf_counter()
    gait = None if s.speed_scale else calibrate(robot, tau, s.control_steps)
    scale = s.speed_scale or 1.0 / gait["speed_m_per_s"]
    half = s.seeds // 2
    learning = torch.tensor([0.0] * half + [1.0] * half, dtype=torch.float64)
    config = robot_config(tau, s.preset, speed_scale=scale, learning=learning, stroke_filter=s.stroke_filter)
    period = config.period
    context, records, checkpoints = _explore(robot, s, config, out / "exploration" / "segments")
    records = save_records(records, out / "exploration" / "records")
    visits = _visits(robot, records, period, config.eps_stable)

    best, medium = _choose(visits, records)
    width, height = s.video_size
    trail = max(1, round(TRAIL_PERIODS * period / (config.dt * s.control_steps)))
    render = _Frames(width, height, s.frame_every, trail) if s.video else None
    top = _replay(robot, s, config, context, records, checkpoints, best, render)
    mid = _replay(robot, s, config, context, records, checkpoints, medium, None)
    body: MujocoBody = context["body"]
    body.close()
    shutil.rmtree(out / "exploration" / "segments")  # in the records now; kept only to resume
    video = None
    if top["frames"]:
        fps = 1.0 / (config.dt * s.control_steps * s.frame_every)
        video = str(write_video(out / "best_behaviour.mp4", top["frames"], fps=fps).name)

    def best_e(members) -> float | None:
        values = [v.max_e for b in members for v in visits[b]]
        return max(values) if values else None

    e_all = records["performance", "E"][..., 0]
    basic, learners = range(half), range(half, s.seeds)
    statistics, stall = _statistics(records, visits, period, config.eps_stable)
    tag = f"{robot.name}, τ = {tau:g} s (T = {period:.2f} s), E = {scale:.3g} · |v̄| (m/s)"
    figures = {
        "robot": robot,
        "records": records,
        "visits": visits,
        "columns": [("basic", basic), ("with reflex learning", learners)],
        "tag": tag,
        "period": period,
        "muscle_names": list(body.muscle_names),
        "best": best,
        "medium": medium,
        "top": top,
        "mid": mid,
        "best_kind": "learning" if learning[best.system] > 0 else "basic",
    }
    return RobotExploration(
        robot=robot.name,
        limbs=dict(zip(robot.limb_names, robot.limb_muscles, strict=True)),
        simulated_time_s=float(records["time"][0, -1]),
        seeds={"basic": [s.seed + b for b in basic], "learning": [s.seed + b for b in learners]},
        best_E_in_a_visit={"basic": best_e(basic), "learning": best_e(learners)},
        best_E_at_any_time={"basic": float(e_all[:half].max()), "learning": float(e_all[half:].max())},
        visits={"basic": sum(len(visits[b]) for b in basic), "learning": sum(len(visits[b]) for b in learners)},
        best_behaviour=_behaviour_summary(best, top, records, period, learning),
        medium_behaviour=_behaviour_summary(medium, mid, records, period, learning),
        speed_scale=scale,
        hand_set_gait=gait,
        tau=tau,
        period_T_s=period,
        dt=config.dt,
        control_step_s=config.dt * s.control_steps,
        physics_dt=body.physics_dt,
        scheme=context["scheme"],
        min_visit_duration_s=period,
        video=video,
        render_error=top["render_error"],
        exploration_wall_s=context["wall_s"],
        total_wall_s=time.perf_counter() - started,
        config=config.summary(),
        settings=asdict(s),
        seed_statistics=statistics,
        stall=stall,
        figures=figures,
    )


def save_records(records: TensorDict, folder: Path) -> TensorDict:
    """``records`` memory-mapped into ``folder`` (replacing what a killed study left there)."""
    if folder.exists():
        shutil.rmtree(folder)
    return records.memmap(prefix=str(folder))


def plot_robot_figures(result: RobotExploration, out: Path) -> None:
    """The figures of an :func:`explore_robot` computed in this process (see the module
    docstring), into ``out``."""
    if result.figures is None:
        raise ValueError("a loaded RobotExploration holds no records: plot one computed in this process")
    f, out = result.figures, Path(out)
    robot, records, visits, tag, period = f["robot"], f["records"], f["visits"], f["tag"], f["period"]
    t = records["time"][0].numpy()
    plot_time_courses(
        t,
        records["performance", "E"].numpy(),
        records["controller", "E_d"].numpy(),
        records["controller", "mu"].numpy(),
        f["columns"],
        out / "time_courses.png",
        title=tag,
    )
    groups = [_group(label, list(members), visits, records, robot) for label, members in f["columns"]]
    plot_limb_phase_exploration(groups, out / "fig11_limb_phases.png", title=f"Figure 11: {tag}")
    plot_visit_performance(groups, float(t[-1]), out / "fig12_visits.png", title=f"Figure 12: {tag}")
    top, mid, best, medium = f["top"], f["mid"], f["best"], f["medium"]
    frames = top["frames"]
    n = result.settings["snapshots"]
    picks = np.linspace(0, len(frames) - 1, min(n, len(frames))).round().astype(int) if frames else []
    plot_snapshots(
        [frames[i] for i in picks],
        [top["frame_times"][i] for i in picks],
        top["time"],
        top["com"],
        top["sites"],
        list(robot.sites),
        out / robot.snapshot_figure,
        colours=[TRAIL_COLOURS[s % len(TRAIL_COLOURS)] for s in range(len(robot.sites))],
        title=f"best behaviour: system {best.system} ({f['best_kind']}), E = {best.e:.2f}; {tag}",
    )
    names = f["muscle_names"]
    plot_oscillations(
        [
            _oscillations(robot, names, f"high performer (system {best.system}, E = {best.e:.2f})", top, period),
            _oscillations(robot, names, f"medium performer (system {medium.system}, E = {medium.e:.2f})", mid, period),
        ],
        out / "fig15_oscillations.png",
        title=f"Figure 15: {tag}",
    )
    _plot_statistics(records, result.seed_statistics, period, out, tag)


def analyse_run(robot: Robot, folder: Path) -> dict:
    """The statistics of a finished exploration in ``folder`` (its ``summary.json`` and
    ``exploration/records``) computed again, as :func:`explore_robot` computes them: writes
    ``statistics.json`` (``seed_statistics`` and ``stall``), ``statistics.md`` (the same as
    tables), ``fig11_histograms_ci.png`` and ``stall.png`` into ``folder`` and returns what it
    wrote."""
    folder = Path(folder)
    summary = json.loads((folder / "summary.json").read_text())
    if summary["robot"] != robot.name:
        raise ValueError(f"{folder} holds a {summary['robot']} exploration, not a {robot.name} one")
    records = TensorDict.load_memmap(folder / "exploration" / "records")
    period = summary["period_T_s"]
    eps = summary.get("config", {}).get("eps_stable", EPS_STABLE)
    statistics, stall = _statistics(records, _visits(robot, records, period, eps), period, eps)
    out = {"seed_statistics": statistics, "stall": stall}
    (folder / "statistics.json").write_text(json.dumps(strict_json(out), indent=1))
    (folder / "statistics.md").write_text(statistics_tables(statistics, stall))
    tag = f"{robot.name}, {records.batch_size[0]} systems x {float(records['time'][0, -1]):g} s"
    _plot_statistics(records, statistics, period, folder, tag)
    return out


# -- the robots and their command line -----------------------------------------------------------
SWIMMER = Robot(
    name="swimmer",
    make_body=lambda batch: swimmer_body(batch=batch),
    limb_names=("arm 1", "arm 2", "arm 3"),
    limb_muscles=(0, 2, 4),
    gait_phases=pair_phases((0.0, math.pi, math.pi)),
    gait="arm phases (0, pi, pi), flexor and extensor of each arm in antiphase (shared/BODIES.md)",
    sites=("fin_tip_0", "fin_tip_1", "fin_tip_2"),
    second_joints=("fin_0", "fin_1", "fin_2"),
    camera="top",
    tau=0.2,
    snapshot_figure="fig13_best_snapshots.png",
)


def trot_phases() -> tuple[float, ...]:
    """The hand-set trot's CPG phases: diagonal pairs (front left with back right) in phase, the
    other pair in antiphase; a leg's horizontal hip swings it forward (the flexor or, on the left
    side, where the joint's sign is reversed, the extensor) a quarter period after its lift."""
    swing, lift = [], []
    for leg, azimuth in LEGS.items():
        phase = 0.0 if leg in ("front_left", "back_right") else math.pi
        swing.append(phase + (0.0 if math.sin(azimuth) < 0 else math.pi))
        lift.append(phase + math.pi / 2)
    return pair_phases(swing + lift)


QUADRUPED = Robot(
    name="quadruped",
    make_body=lambda batch: quadruped_body(batch=batch),
    limb_names=tuple(leg.replace("_", " ") for leg in LEGS),
    limb_muscles=(0, 2, 4, 6),
    gait_phases=trot_phases(),
    gait="trot: diagonal legs in phase, each lift a quarter period ahead of the forward swing",
    sites=tuple(f"foot_{leg}" for leg in LEGS),
    second_joints=(),
    camera="side",
    tau=0.2,
    snapshot_figure="fig16_best_snapshots.png",
)


def robot_parser(robot: Robot, doc: str) -> argparse.ArgumentParser:
    """The robot recipes' command line (:class:`RobotSettings`' options), for a recipe to extend."""
    d = RobotSettings()
    p = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path(f"runs/{robot.name}_explore"), help="output folder (new)")
    p.add_argument("--seeds", type=int, default=d.seeds, help="systems in the batch: half basic, half learning")
    p.add_argument("--duration", type=float, default=d.duration, help="simulated seconds of exploration")
    p.add_argument("--seed", type=int, default=d.seed, help="the first system's seed (system b uses seed + b)")
    p.add_argument("--tau", type=float, default=robot.tau, help="CPG time constant (s); period = 8.1128 tau")
    p.add_argument("--control-steps", type=int, default=d.control_steps, help="neural steps of 0.01 s per control step")
    p.add_argument("--every", type=int, default=d.every, help="record the exploration every this many neural steps")
    p.add_argument("--checkpoint", type=float, default=d.checkpoint, help="seconds between the replay checkpoints")
    p.add_argument("--speed-scale", type=float, default=None, help="E per m/s (default: 1 / hand-set gait speed)")
    p.add_argument("--window", type=float, default=d.window, help="seconds of each replayed behaviour")
    p.add_argument("--snapshots", type=int, default=d.snapshots, help="snapshots in the snapshot figure")
    p.add_argument("--video-size", type=str, default="x".join(map(str, d.video_size)), help="frame size WxH")
    p.add_argument("--frame-every", type=int, default=d.frame_every, help="render every this many control steps")
    p.add_argument("--no-video", action="store_true", help="skip rendering (frames and MP4)")
    p.add_argument(
        "--stroke-filter",
        type=float,
        default=None,
        metavar="PERIODS",
        help="low-pass E a second time over this many CPG periods before eqs (9)-(10) (default: as printed)",
    )
    p.add_argument(
        "--preset",
        choices=tuple(PRESETS),
        default=d.preset,
        help="the neural readings (default working: every printed value; authors_aspiration: with the authors'"
        " two-level aspiration)",
    )
    p.add_argument(
        "--stepping",
        choices=list(_COMPILE),
        default=d.stepping,
        help="the neural steps: fused into one C++ loop (seconds to compile), eager, or torch.compile'd",
    )
    return p


def robot_settings(p: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[Path, RobotSettings]:
    """The output folder and :class:`RobotSettings` of ``args`` parsed by :func:`robot_parser`'s ``p``."""
    try:
        width, height = (int(v) for v in args.video_size.lower().split("x"))
    except ValueError:
        p.error(f"--video-size must be WxH, got {args.video_size!r}")
    names = ("seeds", "duration", "seed", "tau", "control_steps", "every", "checkpoint", "speed_scale", "window")
    names += ("snapshots", "frame_every", "stepping", "stroke_filter", "preset")
    try:
        settings = RobotSettings(
            **{k: getattr(args, k) for k in names}, video_size=(width, height), video=not args.no_video
        )
    except ValueError as err:
        p.error(str(err))
    return args.out, settings


def robot_main(robot: Robot, argv: Sequence[str] | None = None, doc: str | None = None) -> dict:
    """A robot recipe: parse ``argv``, run :func:`explore_robot` into a new ``--out``, draw its
    figures, save its ``summary.json`` and print it with :func:`statistics_lines`; returns the
    summary. With ``--analyse RUN``, only :func:`analyse_run` on RUN."""
    p = robot_parser(robot, doc or __doc__)
    p.add_argument(
        "--analyse",
        type=Path,
        default=None,
        metavar="RUN",
        help="run nothing: compute the statistics of the finished exploration in RUN again (statistics.json)",
    )
    args, resume = parse_resumable(p, argv)
    if args.analyse is not None:
        found = analyse_run(robot, args.analyse)
        print(f"{robot.name}: statistics of {args.analyse} written to {args.analyse / 'statistics.json'}")
        print("\n".join(statistics_lines(found["seed_statistics"], found["stall"])))
        return found
    out, settings = robot_settings(p, args)
    new_study(out, args, resume)
    # one intra-op thread: torch's OpenMP workers otherwise spin against MuJoCo's batch threads
    torch.set_num_threads(1)
    result = explore_robot(robot, settings, out)
    plot_robot_figures(result, out)
    result.save(out / "summary.json")
    (out / "statistics.md").write_text(statistics_tables(result.seed_statistics, result.stall))
    best = result.best_E_in_a_visit
    print(
        f"{robot.name}: {settings.seeds} systems over {result.simulated_time_s:g} s; best E in a visit: basic "
        f"{best['basic']}, learning {best['learning']}; "
        f"best behaviour straightness {result.best_behaviour['window_path']['straightness']:.2f}; wrote {out}"
    )
    print("\n".join(statistics_lines(result.seed_statistics, result.stall)))
    return result.to_json()
