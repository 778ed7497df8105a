"""The Darwinian variant's arms (beyond the paper, sections 5-6's further work): the paper's
single lineage, the archive of the best visits and the island model, run on the mass-spring or a
robot at equal simulated time per system.

An island of ``island_size`` bodies counts as one system: its bodies share the system's budget of
simulated time (each runs ``periods / island_size``), so that every arm spends the same body-time
per system. The island model's migration (:func:`~neurobody.blocks.archive.migrate`) acts between
runs of ``migration_periods``: a block never mixes the systems of a batch.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import torch
from tensordict import TensorDict

from ...analysis import random_phases
from ...architectures import PaperConfig
from ...architectures.paper import PRESETS
from ...blocks.archive import WEIGHTINGS, migrate
from ...blocks.constants import PERIOD
from ...simulator import Simulator
from ...stepping import mode_of
from ..massspring import massspring_circuit
from ..robot_engine import RobotSettings, calibrated_scale, explore, robot_config
from ..robot_registry import ROBOTS, load_robot

__all__ = ["ARMS", "DarwinianSettings", "Arm", "arm_config", "migration_between", "run_arm", "run_segments"]

#: the arms: the paper's single lineage, the archive (one body), islands of bodies with archives
#: that migrate, and the same islands isolated (no migration: restarts in parallel, the control)
ARMS = ("single", "archive", "islands", "isolated")
#: the records each arm keeps
RECORD = ("controller.mu", "performance.E", "phase.phi")


@dataclass(frozen=True)
class DarwinianSettings:
    """The sizes and settings of the Darwinian comparison.

    Attributes:
        robot: ``""`` for the mass-spring, else a robot's name (``"quadruped"``, ``"swimmer"``).
        systems: systems per arm (an island of bodies is one system).
        periods: simulated CPG periods per system (an island's bodies share them).
        seed: the initial phases' seed (the arms share the first ``systems`` starts).
        arms: the arms to run (of :data:`ARMS`; robots add ``cma_es``, the evolutionary baseline).
        archive_size: visits kept in each archive (PaperConfig.archive_size).
        weighting: the archive's fitness weights, ``rank`` or ``softmax``.
        pressure: the selection pressure (rank exponent, or softmax's 1 / E scale).
        pull: the pull towards the archive's combination while exploring (per CPG period).
        min_visit: visits shorter than this (CPG periods) are not archived.
        island_size: bodies per island.
        migration_periods: CPG periods between migrations.
        migrants: visits each body sends its ring neighbour at a migration.
        threshold: the E whose first time of reach is reported (``None``: 0.9 on the mass-spring,
            1.2 on a robot).
        good: on a robot, visits (and CMA-ES episodes) at or above this E count as gaits.
        gait_radius: gaits closer than this on the torus of limb phases (rad) are one.
        every: record every this many neural steps.
        dt: the mass-spring's neural step (s; ``None``: the preset's, 0.01; a robot keeps 0.01).
        speed_scale: on a robot, E per m/s (``None``: 1 / the hand-set gait's speed, measured first).
        preset: the neural readings (a PaperConfig preset; ``None``: authors_aspiration on the
            mass-spring, working on a robot).
        stepping: the neural steps (``fused``: one C++ loop).
    """

    robot: str = ""
    systems: int = 16
    periods: float = 2000.0
    seed: int = 0
    arms: tuple[str, ...] = ARMS
    archive_size: int = 5
    weighting: str = "rank"
    pressure: float = 1.0
    pull: float = 1.0
    min_visit: float = 1.0
    island_size: int = 4
    migration_periods: float = 50.0
    migrants: int = 1
    threshold: float | None = None
    good: float = 0.5
    gait_radius: float = 0.5
    every: int = 50
    dt: float | None = None
    speed_scale: float | None = None
    preset: str | None = None
    stepping: str = "fused"

    def __post_init__(self) -> None:
        known = ARMS + (("cma_es",) if self.robot else ())
        if self.robot and self.robot not in ROBOTS:
            raise ValueError(f"robot must be '' (the mass-spring) or one of {', '.join(ROBOTS)}, got {self.robot!r}")
        if not self.arms or set(self.arms) - set(known):
            raise ValueError(f"arms must be some of {', '.join(known)}, got {self.arms}")
        if self.weighting not in WEIGHTINGS:
            raise ValueError(f"weighting must be one of {', '.join(WEIGHTINGS)}, got {self.weighting!r}")
        if self.preset is not None and self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {self.preset!r}")
        mode_of(self.stepping)
        if min(self.systems, self.archive_size, self.island_size, self.migrants, self.every) < 1:
            raise ValueError("systems, archive_size, island_size, migrants and every must be >= 1")
        if self.migrants > self.archive_size:
            raise ValueError(f"migrants ({self.migrants}) cannot exceed archive_size ({self.archive_size})")
        for name in ("periods", "pull", "migration_periods", "gait_radius"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if self.dt is not None and not (self.dt > 0 and not self.robot):
            raise ValueError(f"dt must be > 0 and is the mass-spring's only (a robot steps 0.01 s), got {self.dt}")
        if self.pressure < 0 or self.min_visit < 0:
            raise ValueError(f"pressure and min_visit must be >= 0, got {self.pressure} and {self.min_visit}")

    @property
    def reach(self) -> float:
        """The threshold of the time to reach."""
        return self.threshold if self.threshold is not None else (1.2 if self.robot else 0.9)

    def bodies(self, arm: str) -> int:
        """Bodies per system of ``arm``."""
        return self.island_size if arm in ("islands", "isolated") else 1


@dataclass
class Arm:
    """One arm's run: its records ``[systems * bodies, T]`` (``time``, ``controller.mu``,
    ``performance.E``, ``phase.phi``), its bodies per system and its wall-clock seconds."""

    name: str
    records: TensorDict
    bodies: int
    wall_s: float


def arm_config(base: PaperConfig, settings: DarwinianSettings, arm: str) -> PaperConfig:
    """``base`` with reflex learning on and, except in the single lineage, the archive."""
    s = settings
    if arm == "single":
        return base.with_(learning=1.0)
    return base.with_(
        learning=1.0,
        archive_size=s.archive_size,
        archive_weighting=s.weighting,
        archive_pressure=s.pressure,
        archive_pull=s.pull,
        archive_min_visit=s.min_visit,
    )


def migration_between(island_size: int, migrants: int) -> Callable[[TensorDict], TensorDict]:
    """What acts on a batch's state between two runs: :func:`~neurobody.blocks.archive.migrate`
    on its archives, in islands of ``island_size`` rows."""

    def between(state: TensorDict) -> TensorDict:
        fitness, members = migrate(state["archive", "fitness"], state["archive", "members"], island_size, migrants)
        state = state.clone()
        state["archive", "fitness"], state["archive", "members"] = fitness, members
        return state

    return between


def run_segments(
    sim: Simulator,
    state: TensorDict,
    duration: float,
    segment: float,
    between: Callable[[TensorDict], TensorDict] | None = None,
) -> TensorDict:
    """``duration`` seconds from ``state`` in runs of ``segment`` (whole samples), ``between``
    applied to the state after each but the last; the runs' records joined (each later run's first
    sample, its predecessor's last, dropped)."""
    step = sim.every
    total = round(duration / sim.dt) // step * step
    length = max(step, round(segment / sim.dt) // step * step)
    pieces, done = [], 0
    while done < total:
        n = min(length, total - done)
        run = sim.run(state, n * sim.dt, t0=done * sim.dt, progress=False)
        pieces.append(run.records if not pieces else run.records[:, 1:])
        state, done = run.state, done + n
        if between is not None and done < total:
            state = between(state)
    return torch.cat(pieces, dim=1)


def _massspring(settings: DarwinianSettings, arm: str) -> TensorDict:
    s = settings
    bodies = s.bodies(arm)
    base = PRESETS[s.preset or "authors_aspiration"]()
    base = base if s.dt is None else base.with_(dt=s.dt)
    config = arm_config(base, s, arm)
    rows = s.systems * bodies
    circuit = massspring_circuit(config, initial_phase=random_phases(rows, s.seed))
    sim = Simulator(circuit, config.dt, record=list(RECORD), every=s.every, stepping=s.stepping, progress=False)
    duration = s.periods * PERIOD / bodies
    islands = arm == "islands"
    segment = s.migration_periods * PERIOD if islands else duration
    between = migration_between(bodies, s.migrants) if islands else None
    return run_segments(sim, circuit.initial_state(rows), duration, segment, between)


def robot_scale(settings: DarwinianSettings) -> tuple[float, float]:
    """A robot's CPG time constant and its speed scale (E = 1: the hand-set gait)."""
    robot = load_robot(settings.robot)
    tau = robot.time_constant(None)
    scale, _ = calibrated_scale(robot, tau, RobotSettings.control_steps, settings.speed_scale)
    return tau, scale


def _robot(settings: DarwinianSettings, arm: str, tau: float, scale: float) -> TensorDict:
    s = settings
    robot = load_robot(s.robot)
    bodies = s.bodies(arm)
    rows = s.systems * bodies
    period = PERIOD * tau
    base = robot_config(tau, s.preset or "working", speed_scale=scale)
    config = arm_config(base, s, arm)
    islands = arm == "islands"
    duration = s.periods * period / bodies
    if rows % 2:
        raise ValueError(f"a robot's batch must be even (RobotSettings), got {rows} bodies: make systems even")
    run_settings = RobotSettings(
        seeds=rows,
        duration=duration,
        seed=s.seed,
        every=s.every,
        checkpoint=s.migration_periods * period if islands else duration,
        speed_scale=scale,
        video=False,
        stepping=s.stepping,
        preset=s.preset or "working",
    )
    between = migration_between(bodies, s.migrants) if islands else None
    _, records, _ = explore(robot, run_settings, config, between=between)
    return records


def run_arm(settings: DarwinianSettings, arm: str, robot_scales: tuple[float, float] | None = None) -> Arm:
    """Run one arm of :data:`ARMS` (``robot_scales``: a robot's ``(tau, speed scale)``,
    :func:`robot_scale`)."""
    start = time.perf_counter()
    if settings.robot:
        records = _robot(settings, arm, *(robot_scales or robot_scale(settings)))
    else:
        records = _massspring(settings, arm)
    return Arm(arm, records, settings.bodies(arm), time.perf_counter() - start)
