"""Re-adaptation after damage on a MuJoCo robot (beyond the paper: the 2015 paper's future work,
the experiment of its 2012 predecessor).

One exploration of :mod:`~neurobody.experiments.robot_engine` (half basic systems, half with reflex
learning, each from its own seed) runs with a damage schedule on its body
(:class:`~bodies.mujoco.MuscleDamage`): at :attr:`DamageSettings.time` the muscles of the
damaged joints keep :attr:`DamageSettings.factor` of their strength (0: the limb is paralysed,
its joints passive). The system first discovers a gait; after the damage its performance drops,
``mu`` rises (eq 9) and the exploration resumes. For each system:

* the pre-damage performance ``E_pre``: the mean E over the ``baseline`` seconds before the damage;
* the recovery time: from the damage to the start of the first stretch of ``hold`` seconds over
  which E, averaged over one CPG period (the strokes' ripple removed), stays at or above
  ``fraction * E_pre``, counted from the first moment after the damage it fell below (a system
  whose E never fell below is *unimpaired*, recovery 0 s);
* the performance regained: the mean E over the last ``baseline`` seconds of the run over ``E_pre``;
* whether the new gait differs from the old: the limb phase differences (Figure 11's,
  :func:`~neurobody.analysis.locomotion.limb_phases`) held over the ``hold`` seconds before the
  damage (the old gait) and over the ``hold`` seconds of the recovery (the new gait; the run's
  last ``hold`` seconds for a system that was not impaired or did not recover), each the
  circular mean of a pattern held with a mean resultant length of at least ``locking`` for every
  limb (a system still exploring holds none); they differ when some limb's phase moved by more
  than ``gait_change`` rad. The CPGs' phases lock whether or not mu is below the stable
  regime's 0.001 (the swimmer holds its strokes at mu = 0.001-0.05), so the gaits are read from
  the locking, not from the stable regime.

:func:`explore_damage` writes ``exploration/records`` and ``before_after_damage.mp4`` (a replay of
one system before the damage and at the run's end, from the exploration's checkpoints: the
replays' E equal the exploration's, ``replay_max_abs_E_difference``);
:func:`plot_damage_figures` writes ``damage_time_courses.png`` and ``damage_limb_phases.png``.
"""

from __future__ import annotations

import logging
import math
import statistics
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from bodies.mujoco import MuscleDamage

from ..analysis.locomotion import limb_phases
from ..analysis.phase_space import circular_mean, wrap
from ..analysis.plotting_damage import DamageTraces, plot_damage_limb_phases, plot_damage_time_courses
from ..analysis.plotting_robots import kind_columns
from ..analysis.robot_stats import Behaviour
from ..blocks.constants import EPS_STABLE
from . import robot_engine as engine
from .cli import add_settings_arguments, parse_study, settings_from
from .results import Result, unsaved
from .robot_engine import RobotSettings
from .robot_registry import Robot
from .robots import robot_parser, robot_settings
from .runs import new_study

logger = logging.getLogger(__name__)

__all__ = ["DamageSettings", "DamageStudy", "SystemRecovery", "damage_main", "explore_damage", "plot_damage_figures"]


@dataclass(frozen=True)
class DamageSettings:
    """What is damaged, when, and how recovery is measured.

    Attributes:
        joints: the damaged joints (both muscles of each pair).
        factor: the strength they keep (0: disabled).
        time: the simulated time of the damage (s).
        fraction: the fraction of the pre-damage performance that counts as recovered.
        baseline: seconds over which the pre-damage and the final performance are averaged.
        hold: seconds the period-averaged E must stay above the target (``None``: 5 CPG periods).
        gait_change: the limb phase shift (rad) beyond which the new gait differs from the old.
        locking: the mean resultant length of every limb phase difference over a window that
            makes it a held gait (1: constant phases).
    """

    joints: tuple[str, ...]
    factor: float = 0.0
    time: float = 600.0
    fraction: float = 0.8
    baseline: float = 100.0
    hold: float | None = None
    gait_change: float = math.pi / 4
    locking: float = 0.9

    def __post_init__(self) -> None:
        object.__setattr__(self, "joints", (self.joints,) if isinstance(self.joints, str) else tuple(self.joints))
        MuscleDamage(self.time, self.joints, self.factor)  # the same checks as the body's
        if not 0 < self.fraction <= 1:
            raise ValueError(f"fraction must be in (0, 1], got {self.fraction}")
        if not 0 < self.baseline <= self.time:
            raise ValueError(f"baseline must be > 0 s and fit before the damage at {self.time} s, got {self.baseline}")
        if self.hold is not None and not self.hold > 0:
            raise ValueError(f"hold must be > 0 s, got {self.hold}")
        if not 0 < self.gait_change <= math.pi:
            raise ValueError(f"gait_change must be in (0, pi] rad, got {self.gait_change}")
        if not 0 < self.locking <= 1:
            raise ValueError(f"locking must be in (0, 1], got {self.locking}")

    def schedule(self) -> tuple[MuscleDamage, ...]:
        """The body's damage schedule."""
        return (MuscleDamage(self.time, self.joints, self.factor),)


@dataclass
class SystemRecovery(Result):
    """One system's response to the damage (see the module docstring).

    ``recovery_time_s`` is ``None`` when it did not recover (0 when unimpaired); the gaits are limb
    phase differences (rad), ``None`` where no pattern was held.
    """

    system: int
    seed: int
    learning: bool
    E_pre: float
    E_low: float
    impaired: bool
    recovery_time_s: float | None
    E_final: float
    regained: float | None
    old_gait: list[float] | None
    new_gait: list[float] | None
    gait_shift_rad: float | None
    new_gait_differs: bool | None


@dataclass
class DamageStudy(Result):
    """A damage exploration's result (``summary.json`` of the damage recipes): each system's
    :class:`SystemRecovery`, their statistics per kind (basic, learning), the replays' check and
    the sizes. ``figures`` (not saved) holds what :func:`plot_damage_figures` draws."""

    robot: str
    damage: dict[str, Any]
    simulated_time_s: float
    seeds: dict[str, list[int]]
    systems: list[SystemRecovery]
    statistics: dict[str, dict[str, Any]]
    speed_scale: float
    hand_set_gait: dict[str, Any] | None
    tau: float
    period_T_s: float
    hold_s: float
    video: str | None
    video_system: int
    replay_max_abs_E_difference: float
    render_error: str | None
    exploration_wall_s: float
    total_wall_s: float
    config: dict[str, Any]
    settings: dict[str, Any]
    figures: dict[str, Any] | None = unsaved()


def period_average(e: np.ndarray, samples: int) -> np.ndarray:
    """The trailing mean of ``e [..., T]`` over ``samples`` samples (fewer at the start)."""
    e = np.asarray(e, dtype=np.float64)
    c = np.concatenate([np.zeros(e.shape[:-1] + (1,)), np.cumsum(e, axis=-1)], axis=-1)
    stop = np.arange(1, e.shape[-1] + 1)
    start = np.maximum(stop - samples, 0)
    return (c[..., stop] - c[..., start]) / (stop - start)


def recovery_time(t: np.ndarray, smooth: np.ndarray, t_damage: float, target: float, hold: float) -> float | None:
    """Seconds from ``t_damage`` to the first stretch of ``hold`` s with ``smooth >= target``,
    counted from its first fall below ``target`` after the damage (0: it never fell; ``None``: it
    did not recover)."""
    after = np.flatnonzero(t >= t_damage)
    below = after[smooth[after] < target]
    if not below.size:
        return 0.0
    dt = t[1] - t[0]
    need = max(1, round(hold / dt))
    ok = np.r_[smooth[below[0] :] >= target, False]
    run = 0
    for k, good in enumerate(ok):
        if good:
            run += 1
            if run >= need:
                return float(t[below[0] + k - need + 1] - t_damage)
        else:
            run = 0
    return None


def held_gait(phi: torch.Tensor, locking: float) -> list[float] | None:
    """The circular mean of limb phase differences ``phi [T, d]`` if every column's mean resultant
    length is at least ``locking`` (a held pattern), else ``None``."""
    resultant = torch.complex(torch.cos(phi), torch.sin(phi)).mean(dim=0).abs()
    return circular_mean(phi, dim=0).tolist() if bool((resultant >= locking).all()) else None


def analyse_recovery(
    records: TensorDict, robot: Robot, damage: DamageSettings, period: float, hold: float, seeds: Sequence[int]
) -> tuple[list[SystemRecovery], DamageTraces]:
    """Each system's :class:`SystemRecovery` from an exploration's records, and the traces the figures draw."""
    t = records["time"][0].numpy()
    if not (t[0] <= damage.time - damage.baseline and damage.time + damage.baseline <= t[-1] + 1e-9):
        raise ValueError(
            f"the run ({t[0]:g}-{t[-1]:g} s) must cover the baseline of {damage.baseline} s before the damage at "
            f"{damage.time} s and after it"
        )
    e = records["performance", "E"][..., 0].numpy()
    mu = records["controller", "mu"][..., 0].numpy()
    limbs = limb_phases(records["phase", "phi"], robot.limb_muscles)
    dt = float(t[1] - t[0])
    smooth = period_average(e, max(1, round(period / dt)))
    pre = (t >= damage.time - damage.baseline) & (t < damage.time)
    final = t > t[-1] - damage.baseline
    half = e.shape[0] // 2
    out = []
    for b in range(e.shape[0]):
        e_pre, e_final = float(e[b, pre].mean()), float(e[b, final].mean())
        target = damage.fraction * e_pre
        rec = recovery_time(t, smooth[b], damage.time, target, hold)
        after = t >= damage.time
        stop = after & (t < damage.time + rec) if rec else after
        start = damage.time + rec if rec else t[-1] - hold
        windows = ((t >= damage.time - hold) & (t < damage.time), (t >= start - 1e-9) & (t < start + hold - 1e-9))
        old, new = (held_gait(limbs[b, torch.from_numpy(w)], damage.locking) for w in windows)
        shift = None if old is None or new is None else float(wrap(torch.tensor(new) - torch.tensor(old)).abs().max())
        out.append(
            SystemRecovery(
                system=b,
                seed=int(seeds[b]),
                learning=b >= half,
                E_pre=e_pre,
                E_low=float(smooth[b, stop].min()),
                impaired=rec != 0.0,
                recovery_time_s=rec,
                E_final=e_final,
                regained=e_final / e_pre if e_pre > 0 else None,
                old_gait=old,
                new_gait=new,
                gait_shift_rad=shift,
                new_gait_differs=None if shift is None else shift > damage.gait_change,
            )
        )
    traces = DamageTraces(
        time=t,
        e_smooth=smooth,
        mu=mu,
        limbs=limbs.numpy(),
        stable=mu < EPS_STABLE,
        t_damage=damage.time,
        recovery=[(s.recovery_time_s, damage.fraction * s.E_pre) for s in out],
        old_gait=[s.old_gait for s in out],
        new_gait=[s.new_gait for s in out],
        limb_names=list(robot.limb_names),
    )
    return out, traces


def _spread(values: Sequence[float]) -> dict[str, float | None]:
    if not values:
        return {"median": None, "min": None, "max": None}
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def recovery_statistics(systems: Sequence[SystemRecovery]) -> dict[str, Any]:
    """The statistics of some systems: how many were impaired and recovered, their recovery times
    (the impaired ones), the performance regained, the fraction whose new gait differs."""
    impaired = [s for s in systems if s.impaired]
    recovered = [s for s in impaired if s.recovery_time_s is not None]
    judged = [s for s in systems if s.new_gait_differs is not None]
    return {
        "systems": len(systems),
        "impaired": len(impaired),
        "recovered": len(recovered),
        "recovery_time_s": _spread([s.recovery_time_s for s in recovered]),
        "E_pre": _spread([s.E_pre for s in systems]),
        "E_low_over_E_pre": _spread([s.E_low / s.E_pre for s in systems if s.E_pre > 0]),
        "regained": _spread([s.regained for s in systems if s.regained is not None]),
        "gaits_compared": len(judged),
        "new_gaits": sum(s.new_gait_differs for s in judged),
        "new_gait_fraction": sum(s.new_gait_differs for s in judged) / len(judged) if judged else None,
    }


def _video_system(systems: Sequence[SystemRecovery]) -> int:
    """The system the MP4 shows: the recovered impaired one with the highest final E (else any)."""
    recovered = [s for s in systems if s.impaired and s.recovery_time_s is not None]
    return max(recovered or systems, key=lambda s: s.E_final).system


def explore_damage(robot: Robot, damage: DamageSettings, settings: RobotSettings, out: Path) -> DamageStudy:
    """The exploration of ``robot`` damaged as ``damage`` says, each system's recovery, and a
    replay of one system before the damage and at the end; writes ``out / "exploration" /
    "records"`` and (with ``settings.video`` and a GL backend) ``out / "before_after_damage.mp4"``.
    Called again on the ``out`` of a study killed part way, it goes on where the exploration
    stopped (as :func:`~neurobody.experiments.robots.explore_robot`)."""
    s, out = settings, Path(out)
    if not damage.time + damage.baseline <= s.duration:
        raise ValueError(f"the run ({s.duration} s) must last the baseline ({damage.baseline} s) after the damage")
    started = time.perf_counter()
    # the intact body's hand-set gait sets the scale, whenever the damage comes
    setup = engine.setup_exploration(robot, s)
    config, scale = setup.config, setup.speed_scale
    s = replace(s, speed_scale=scale)
    schedule = damage.schedule()
    make = robot.make_body
    damaged = replace(robot, make_body=lambda batch: make(batch).set_damage(schedule))
    half = s.seeds // 2
    period = config.period
    hold = damage.hold if damage.hold is not None else 5 * period
    context, records, checkpoints = engine.run_exploration(damaged, s, config, out)
    seeds = [s.seed + b for b in range(s.seeds)]
    systems, traces = analyse_recovery(records, robot, damage, period, hold, seeds)

    shown = _video_system(systems)
    render = engine.frames_to_render(s, config)
    t_end = float(records["time"][0, -1])
    replays = [
        engine.replay(damaged, s, config, context, records, checkpoints, Behaviour(shown, at, math.nan, None), render)
        for at in (damage.time, t_end)
    ]
    engine.close_exploration(context, out)
    frames = [f for r in replays for f in r.frames]
    video = engine.save_video(out / "before_after_damage.mp4", frames, config.dt * s.control_steps, s.frame_every)
    tag = f"{robot.name}: {', '.join(damage.joints)} at {damage.factor:g} strength from t = {damage.time:g} s"
    return DamageStudy(
        robot=robot.name,
        damage=asdict(damage) | {"hold": hold},
        simulated_time_s=t_end,
        seeds={"basic": seeds[:half], "learning": seeds[half:]},
        systems=systems,
        statistics={
            "basic": recovery_statistics(systems[:half]),
            "learning": recovery_statistics(systems[half:]),
            "all": recovery_statistics(systems),
        },
        speed_scale=scale,
        hand_set_gait=setup.gait,
        tau=setup.tau,
        period_T_s=period,
        hold_s=hold,
        video=video,
        video_system=shown,
        replay_max_abs_E_difference=max(r.deviation for r in replays),
        render_error=replays[0].render_error,
        exploration_wall_s=context.wall_s,
        total_wall_s=time.perf_counter() - started,
        config=config.summary(),
        settings=asdict(s),
        figures={"traces": traces, "tag": tag, "shown": shown},
    )


def plot_damage_figures(result: DamageStudy, out: Path) -> None:
    """The figures of an :func:`explore_damage` computed in this process, into ``out``."""
    if result.figures is None:
        raise ValueError("a loaded DamageStudy holds no records: plot one computed in this process")
    f, out = result.figures, Path(out)
    columns = kind_columns(len(result.systems))
    plot_damage_time_courses(f["traces"], columns, out / "damage_time_courses.png", title=f["tag"])
    plot_damage_limb_phases(f["traces"], columns, f["shown"], out / "damage_limb_phases.png", title=f["tag"])


def damage_main(
    robot: Robot, limbs: dict[str, tuple[str, ...]], argv: Sequence[str] | None = None, doc: str | None = None
) -> dict:
    """A damage recipe: :func:`~neurobody.experiments.robots.robot_parser`'s options and the
    damage's (``--limb`` one of ``limbs``, whose joints are damaged), :func:`explore_damage` into a
    new ``--out``, its figures and ``summary.json``; returns the summary."""
    p = robot_parser(robot, doc or __doc__)
    p.set_defaults(out=Path(f"runs/{robot.name}_damage"), duration=1500.0)
    p.add_argument("--limb", choices=list(limbs), default=next(iter(limbs)), help="the damaged limb")
    add_settings_arguments(p, DamageSettings, skip=("joints",), options={"time": {"flag": "--damage-time"}})
    args, resume = parse_study(p, argv)
    out, settings = robot_settings(p, args)
    try:
        damage = settings_from(args, DamageSettings, joints=limbs[args.limb])
        if not damage.time + damage.baseline <= settings.duration:
            raise ValueError(f"--duration {settings.duration} must last --baseline {damage.baseline} after the damage")
    except ValueError as err:
        p.error(str(err))
    new_study(out, args, resume)
    engine.one_thread()
    result = explore_damage(robot, damage, settings, out)
    plot_damage_figures(result, out)
    result.save(out / "summary.json")
    for kind in ("basic", "learning"):
        st = result.statistics[kind]
        logger.info(
            f"{robot.name} {kind}: {st['recovered']} of {st['impaired']} impaired systems (of {st['systems']}) "
            f"recovered {damage.fraction:g} E_pre; recovery time {st['recovery_time_s']}; regained "
            f"{st['regained']}; new gaits {st['new_gaits']} of {st['gaits_compared']}"
        )
    logger.info(f"wrote {out}")
    return result.to_json()
