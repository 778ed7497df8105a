"""Exploration with and without reflex learning on a MuJoCo robot (Shim & Husbands 2015, sections
4.5-4.6, Figures 11-16): the swimmer (:data:`SWIMMER`), the quadruped (:data:`QUADRUPED`) or any
:class:`~neurobody.experiments.robot_registry.Robot` (:func:`~neurobody.experiments.robot_registry.load_robot`).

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

The engine (:mod:`~neurobody.experiments.robot_engine`) runs the exploration in segments of
``checkpoint`` seconds; after each segment the neural state
and the physics state (:meth:`~bodies.mujoco.MujocoBody.get_state`) are kept, so that the
best and a medium behaviour can be replayed exactly afterwards: the batch is put back at the last
checkpoint before the stretch and run again with dense records, the chosen system's fin-tip or
foot positions traced and its frames rendered (the replay's E equals the exploration's at every
common sample: ``replay_max_abs_E_difference`` in the result).

:func:`explore_robot` writes ``exploration/records`` (the exploration's samples as a
memory-mapped TensorDict) and ``best_behaviour.mp4``; :func:`plot_robot_figures` writes
(:mod:`~neurobody.analysis.plotting_robots`)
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
import logging
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from tensordict import TensorDict

from ..analysis.plotting_robots import (
    ExplorationFigures,
    kind_columns,
    plot_exploration_figures,
    plot_exploration_statistics,
)
from ..analysis.robot_stats import (
    behaviour_summary,
    choose_behaviours,
    exploration_statistics,
    robot_visits,
    statistics_lines,
    statistics_tables,
)
from ..architectures.paper import PRESETS
from ..blocks.constants import EPS_STABLE
from .cli import VIDEO_SIZE, add_settings_arguments, checked_settings, parse_study, recipe_parser
from .results import Result, strict_json, unsaved
from .robot_engine import (
    STEPPING,
    RobotSettings,
    close_exploration,
    frames_to_render,
    one_thread,
    replay,
    run_exploration,
    save_video,
    setup_exploration,
)
from .robot_registry import Robot
from .runs import new_study

logger = logging.getLogger(__name__)

__all__ = [
    "RobotExploration",
    "analyse_run",
    "explore_robot",
    "plot_robot_figures",
    "robot_main",
    "robot_parser",
    "robot_settings",
]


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
    figures: ExplorationFigures | None = unsaved()


def explore_robot(robot: Robot, settings: RobotSettings, out: Path) -> RobotExploration:
    """The exploration of ``robot`` with and without reflex learning, its visits, and replays of
    the best and a medium behaviour; writes ``out / "exploration" / "records"`` and (with
    ``settings.video`` and a GL backend) ``out / "best_behaviour.mp4"``. The exploration streams
    to ``out / "exploration" / "segments"`` (removed at the end), so that a study killed part way
    and called again on ``out`` goes on where it stopped, with the same numbers."""
    s, out = settings, Path(out)
    started = time.perf_counter()
    setup = setup_exploration(robot, s)
    config, learning, scale = setup.config, setup.learning, setup.speed_scale
    period = config.period
    context, records, checkpoints = run_exploration(robot, s, config, out)
    visits = robot_visits(records, robot.limb_muscles, period, config.eps_stable)

    best, medium = choose_behaviours(visits, records)
    top = replay(robot, s, config, context, records, checkpoints, best, frames_to_render(s, config))
    mid = replay(robot, s, config, context, records, checkpoints, medium, None)
    body = context.body
    close_exploration(context, out)
    video = save_video(out / "best_behaviour.mp4", top.frames, config.dt * s.control_steps, s.frame_every)

    def best_e(members) -> float | None:
        values = [v.max_e for b in members for v in visits[b]]
        return max(values) if values else None

    e_all = records["performance", "E"][..., 0]
    half = s.seeds // 2
    basic, learners = range(half), range(half, s.seeds)
    statistics, stall = exploration_statistics(records, visits, period, config.eps_stable)
    figures = ExplorationFigures(
        records=records,
        visits=visits,
        columns=kind_columns(s.seeds),
        tag=f"{robot.name}, τ = {setup.tau:g} s (T = {period:.2f} s), E = {scale:.3g} · |v̄| (m/s)",
        period=period,
        limb_muscles=robot.limb_muscles,
        sites=robot.sites,
        second_joints=robot.second_joints,
        muscle_names=list(body.muscle_names),
        snapshot_figure=robot.snapshot_figure,
        snapshots=s.snapshots,
        best=best,
        medium=medium,
        top=top,
        mid=mid,
        best_kind="learning" if learning[best.system] > 0 else "basic",
        statistics=statistics,
    )
    return RobotExploration(
        robot=robot.name,
        limbs=dict(zip(robot.limb_names, robot.limb_muscles, strict=True)),
        simulated_time_s=float(records["time"][0, -1]),
        seeds={"basic": [s.seed + b for b in basic], "learning": [s.seed + b for b in learners]},
        best_E_in_a_visit={"basic": best_e(basic), "learning": best_e(learners)},
        best_E_at_any_time={"basic": float(e_all[:half].max()), "learning": float(e_all[half:].max())},
        visits={"basic": sum(len(visits[b]) for b in basic), "learning": sum(len(visits[b]) for b in learners)},
        best_behaviour=behaviour_summary(best, top, records, period, learning),
        medium_behaviour=behaviour_summary(medium, mid, records, period, learning),
        speed_scale=scale,
        hand_set_gait=setup.gait,
        tau=setup.tau,
        period_T_s=period,
        dt=config.dt,
        control_step_s=config.dt * s.control_steps,
        physics_dt=body.physics_dt,
        scheme=context.scheme,
        min_visit_duration_s=period,
        video=video,
        render_error=top.render_error,
        exploration_wall_s=context.wall_s,
        total_wall_s=time.perf_counter() - started,
        config=config.summary(),
        settings=asdict(s),
        seed_statistics=statistics,
        stall=stall,
        figures=figures,
    )


def plot_robot_figures(result: RobotExploration, out: Path) -> None:
    """The figures of an :func:`explore_robot` computed in this process
    (:func:`~neurobody.analysis.plotting_robots.plot_exploration_figures`), into ``out``."""
    if result.figures is None:
        raise ValueError("a loaded RobotExploration holds no records: plot one computed in this process")
    plot_exploration_figures(result.figures, out)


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
    statistics, stall = exploration_statistics(
        records, robot_visits(records, robot.limb_muscles, period, eps), period, eps
    )
    out = {"seed_statistics": statistics, "stall": stall}
    (folder / "statistics.json").write_text(json.dumps(strict_json(out), indent=1))
    (folder / "statistics.md").write_text(statistics_tables(statistics, stall))
    tag = f"{robot.name}, {records.batch_size[0]} systems x {float(records['time'][0, -1]):g} s"
    plot_exploration_statistics(records, statistics, period, folder, tag)
    return out


# -- the command line ---------------------------------------------------------------------------
#: what every robot exploration recipe's help ends with
EXPLORE_EPILOG = """\
Outputs: time courses, Figures 11, 12, 13 (or 16) and 15, an MP4, summary.json with the
statistics over seeds and statistics.md (neurobody.experiments.robots; docs/robots_at_scale.md)."""


def robot_parser(robot: Robot, doc: str) -> argparse.ArgumentParser:
    """The robot recipes' command line (:class:`RobotSettings`' fields as options, the CPG time
    constant the robot's by default), for a recipe to extend."""
    p = recipe_parser(doc, f"runs/{robot.name}_explore", EXPLORE_EPILOG)
    options = {"video_size": VIDEO_SIZE, "stroke_filter": {"metavar": "PERIODS"}, "preset": {"choices": tuple(PRESETS)}}
    options["stepping"] = {"choices": list(STEPPING)}
    add_settings_arguments(p, RobotSettings, defaults={"tau": robot.tau}, options=options)
    return p


def robot_settings(p: argparse.ArgumentParser, args: argparse.Namespace) -> tuple[Path, RobotSettings]:
    """The output folder and :class:`RobotSettings` of ``args`` parsed by :func:`robot_parser`'s ``p``."""
    return args.out, checked_settings(p, args, RobotSettings)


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
    args, resume = parse_study(p, argv)
    if args.analyse is not None:
        found = analyse_run(robot, args.analyse)
        logger.info(f"{robot.name}: statistics of {args.analyse} written to {args.analyse / 'statistics.json'}")
        logger.info("\n".join(statistics_lines(found["seed_statistics"], found["stall"])))
        return found
    out, settings = robot_settings(p, args)
    new_study(out, args, resume)
    one_thread()
    result = explore_robot(robot, settings, out)
    plot_robot_figures(result, out)
    result.save(out / "summary.json")
    (out / "statistics.md").write_text(statistics_tables(result.seed_statistics, result.stall))
    best = result.best_E_in_a_visit
    logger.info(
        f"{robot.name}: {settings.seeds} systems over {result.simulated_time_s:g} s; best E in a visit: basic "
        f"{best['basic']}, learning {best['learning']}; "
        f"best behaviour straightness {result.best_behaviour['window_path']['straightness']:.2f}; wrote {out}"
    )
    logger.info("\n".join(statistics_lines(result.seed_statistics, result.stall)))
    return result.to_json()
