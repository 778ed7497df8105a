"""Exploration under noise (beyond the paper; its sections 5-6 ask that the method "cope with
noise"): the mass-spring exploration of sections 4.3-4.4, basic against learning, with sensor
noise on the afferents and motor noise on the alpha commands
(:class:`~neurobody.blocks.afferents.SensorNoise`, :class:`~neurobody.blocks.motor.MotorNoise`,
Ornstein-Uhlenbeck processes of stationary standard deviation ``level`` and correlation time
``tau``), at several levels.

Per level: whether the two rotating waves of the stable regime still hold (Figure 4's grid at
``mu = 0``, :func:`wave_test`), and on each seed set the mechanism test and claim (e) over
independently seeded systems (:mod:`neurobody.experiments.claims`), with two questions beside
them: does learning still help (claim (e)'s verdict at each level), and does noise help the
search (stochastic resonance: each kind's visits per system and best E against the same kind
without noise, a difference with its bootstrap interval over systems).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor

from ..analysis import Landscape, phase_grid, random_phases
from ..analysis.plotting_noise import plot_noise_levels
from ..analysis.verdicts import compare_measure
from ..architectures import PaperConfig
from ..architectures.paper import PRESETS
from ..blocks.afferents import SensorNoise
from ..blocks.constants import PERIOD
from ..blocks.motor import MotorNoise, homosynaptic_weights
from ..circuit import Circuit, parse_ref
from ..simulator import Simulator
from .exploration import RECORD, analyse, exploration_claims
from .exploration.settings import DEFAULT_PRESET
from .massspring import massspring_circuit
from .results import Result
from .runs import DEFAULT_STEPPING, Stepping

__all__ = [
    "NoiseSettings",
    "NoiseStudy",
    "noise_study",
    "noisy_circuit",
    "noisy_massspring",
    "explore_levels",
    "search_against_noiseless",
    "statistics_table",
    "plot_noise_study",
    "wave_tests",
]

log = logging.getLogger("neurobody.noise")


def noisy_circuit(circuit: Circuit, dt: float, level: float | Tensor, tau: float, seed: int | Tensor = 0) -> Circuit:
    """``circuit`` (the paper's, around any body) with sensor noise on the afferents and motor
    noise on the command the body reads: every reader of ``afferents.afferents``, ``.ia`` and
    ``.ii`` reads :class:`~neurobody.blocks.afferents.SensorNoise`'s instead, and ``body`` reads
    :class:`~neurobody.blocks.motor.MotorNoise`'s ``alpha`` (the plasticity keeps the noiseless
    alpha, the neuron's own activity). Both are Ornstein-Uhlenbeck processes of stationary
    standard deviation ``level`` (float or ``[B]``) and correlation time ``tau`` (s). System ``b``'s
    sensor noise draws the stream ``seed + b`` (``seed[b]`` for a ``[B]`` tensor of seeds) and its
    motor noise that plus ``2**31``, so seeds must stay below ``2**31``. ``level = 0`` gives the noiseless run
    exactly."""
    if not tau > 0:
        raise ValueError(f"tau must be > 0 s, got {tau!r}")
    n = circuit.blocks["alpha"].ports("output")["alpha"].shape[0]
    theta = 1.0 / tau
    sigma = torch.as_tensor(level, dtype=torch.float64) * math.sqrt(2.0 * theta)
    wires = []
    for wire in circuit.describe()["wires"]:
        src, dst = (parse_ref(w.strip()) for w in wire.split("->"))
        if src.block == "afferents":
            wires.append(f"sensor_noise.{src.port} -> {dst}")
        elif str(src) == "alpha.alpha" and dst.block == "body":
            wires.append(f"motor_noise.alpha -> {dst}")
    blocks = {
        "sensor_noise": SensorNoise(n, sigma, theta, dt, seed=seed),
        "motor_noise": MotorNoise(n, sigma, theta, dt, seed=seed + 2**31),
    }
    wires += ["afferents.afferents -> sensor_noise.afferents", "alpha.alpha -> motor_noise.alpha"]
    return circuit.rewired(blocks, wires)


def noisy_massspring(level: float | Tensor, tau: float, seed: int | Tensor = 0):
    """A circuit builder ``build(config, initial_phase)`` (as :func:`massspring_circuit`) whose
    circuits carry :func:`noisy_circuit`'s noise."""

    def build(config: PaperConfig, initial_phase: float | Tensor = 0.0) -> Circuit:
        return noisy_circuit(massspring_circuit(config, initial_phase=initial_phase), config.dt, level, tau, seed)

    return build


@dataclass(frozen=True)
class NoiseSettings:
    """The noise study's sizes.

    Attributes:
        levels: the noise levels, the stationary standard deviation of both noises (the first
            should be 0, the reference).
        tau: the noises' correlation time (s).
        periods: exploration run length in CPG periods per system.
        seeds: systems of each kind (basic, learning) per seed set.
        seed_sets: the seed sets (each gives the initial phases and the noise streams).
        every: sample the logs every this many steps.
        wave_grid: the wave test's grid points per axis (Figure 4's procedure).
        wave_revolutions: the wave test's run length in periods.
        wave_tolerance: a grid run ends on a wave when its last ten Poincare points spread less
            than this (rad).
        preset: the configuration, a name of :data:`~neurobody.architectures.paper.PRESETS`.
    """

    levels: tuple[float, ...] = (0.0, 0.3, 2.0)
    tau: float = 1.0
    periods: float = 1000.0
    seeds: int = 16
    seed_sets: tuple[int, ...] = (0, 1)
    every: int = 100
    wave_grid: int = 4
    wave_revolutions: float = 200.0
    wave_tolerance: float = 0.2
    preset: str = DEFAULT_PRESET

    def __post_init__(self) -> None:
        if not self.levels or min(self.levels) < 0:
            raise ValueError(f"levels must be a non-empty tuple of values >= 0, got {self.levels}")
        if not self.tau > 0:
            raise ValueError(f"tau must be > 0 s, got {self.tau}")
        if min(self.seeds, self.every, self.wave_grid) < 1 or not self.seed_sets:
            raise ValueError("seeds, every and wave_grid must be >= 1 and seed_sets non-empty")
        if self.periods <= 3 or self.wave_revolutions <= 0:
            raise ValueError(f"periods must exceed 3 and wave_revolutions be > 0, got {self.periods}")
        if self.preset not in PRESETS:
            raise ValueError(f"unknown preset {self.preset!r}; choose from {', '.join(PRESETS)}")


def wave_tests(config: PaperConfig, settings: NoiseSettings, stepping: Stepping) -> list[dict[str, Any]]:
    """Do the rotating waves hold at each level? Figure 4's grid at ``mu = 0`` (no learning) with
    the noise, every level's grid in one batch (noise streams ``7919 + j`` for grid point ``j``),
    with no noise besides. A run *ends on* a pattern when its last ten Poincare points spread less
    than ``settings.wave_tolerance`` rad, and *on a wave* when that pattern lies within 0.3 rad of
    one of the two waves (the noiseless grid's two largest attractors). The waves hold at a level
    when each still has a run ending on it and the share of runs ending on a wave is at least
    half the noiseless one. Returns per level the share of runs ending on a pattern and on a wave,
    the runs on each wave, the attractors (centre, runs), the waves and the verdict."""
    s = settings
    grid = phase_grid(s.wave_grid)
    size = len(grid)
    levels = (0.0,) + tuple(lv for lv in s.levels if lv != 0)
    per_system = torch.tensor(levels, dtype=torch.float64).repeat_interleave(size)
    streams = 7919 + torch.arange(size, dtype=torch.float64).repeat(len(levels))
    build = noisy_massspring(per_system, s.tau, seed=streams)
    circuit = build(config.with_(fixed_mu=0.0, learning=0.0), initial_phase=grid.repeat(len(levels), 1))
    sim = Simulator(circuit, config.dt, every=10**9, **stepping.options())
    duration = s.wave_revolutions * config.period
    run = sim.run(circuit.initial_state(len(per_system)), duration, progress=False)
    found: dict[float, dict[str, Any]] = {}
    waves, reference = torch.zeros(0, 2, dtype=torch.float64), 0.0
    for i, level in enumerate(levels):
        events = run.select(i * size, (i + 1) * size).events["phase.phase"]
        land = Landscape.from_events(events, grid[:, 1:3], homosynaptic_weights(3), duration)
        attractors = land.attractors(tolerance=s.wave_tolerance)
        if i == 0:
            waves = torch.tensor([c["center"] for c in attractors[:2]], dtype=torch.float64).reshape(-1, 2)
        ended = land.converged(s.wave_tolerance)
        on_wave = [ended & land.ended_near(w.tolist(), 0.3) for w in waves]
        share = float(torch.stack(on_wave).any(0).double().mean()) if on_wave else 0.0
        reference = share if i == 0 else reference
        found[level] = {
            "level": level,
            "ended_on_a_pattern": float(ended.double().mean()),
            "ended_on_a_wave": share,
            "runs_per_wave": [int(w.sum()) for w in on_wave],
            "attractors": attractors,
            "waves": waves.tolist(),
            "waves_hold": len(waves) == 2 and all(bool(w.any()) for w in on_wave) and share >= 0.5 * reference,
        }
    return [found[lv] for lv in s.levels]


def explore_levels(
    config: PaperConfig, settings: NoiseSettings, out: Path, stepping: Stepping
) -> tuple[dict[tuple[float, int], list[dict]], dict[str, Any]]:
    """The exploration at every level and seed set, in one batch saved in ``out``: per level and
    seed set ``k``, ``settings.seeds`` basic and as many learning systems (basic first; system
    ``i`` of both kinds from the same random phases of seed ``k``), whose noise streams are
    ``10**6 k + b`` (``b`` counted within the level and seed set's systems, the motor noise's
    ``2**31`` further on). Returns :func:`analyse`'s per-system summaries by ``(level, k)`` (no
    lock check: a run that ends in the stable regime ends there) and the timing."""
    s = settings
    each = 2 * s.seeds
    cells = [(level, k) for level in s.levels for k in s.seed_sets]
    phases = torch.cat([random_phases(s.seeds, k).repeat(2, 1) for _, k in cells])
    learning = torch.tensor([0.0] * s.seeds + [1.0] * s.seeds, dtype=torch.float64).repeat(len(cells))
    levels = torch.tensor([level for level, _ in cells], dtype=torch.float64).repeat_interleave(each)
    streams = torch.cat([10**6 * k + torch.arange(each, dtype=torch.float64) for _, k in cells])
    circuit = noisy_massspring(levels, s.tau, seed=streams)(config.with_(learning=learning), initial_phase=phases)
    sim = Simulator(circuit, config.dt, record=RECORD, every=s.every, **stepping.options())
    start = time.perf_counter()
    run = sim.run(circuit.initial_state(len(learning)), s.periods * PERIOD, out_dir=out)
    wall = time.perf_counter() - start
    systems = {
        cell: analyse(run.select(i * each, (i + 1) * each), s.seeds, config.eps_stable)[0]
        for i, cell in enumerate(cells)
    }
    timing = {
        "systems": len(learning),
        "wall_s": wall,
        "system_steps_per_s": len(learning) * run.steps / wall,
        "stepping": str(sim.stepping),
    }
    return systems, timing


#: the search's measures, per system: (name, numerator, denominator or None)
SEARCH_MEASURES = (
    ("visits per system", lambda s: s["visits"], None),
    ("best E in a visit", lambda s: s["max_E_in_visits"] if s["max_E_in_visits"] is not None else 0.0, None),
    ("share of visits reaching E >= 0.9", lambda s: s["visits_with_max_E_ge_0.9"], lambda s: s["visits"]),
    ("time in quadrant A", lambda s: s["time_in_A_fraction"], None),
)


def _column(systems: list[dict], kind: str, key) -> np.ndarray:
    values = [key(s) for s in systems if s["kind"] == kind]
    return np.array([0.0 if v is None or not math.isfinite(v) else v for v in values], dtype=np.float64)


def search_against_noiseless(reference: list[dict], noisy: list[dict]) -> dict[str, dict[str, Any]]:
    """Does noise help the search? For each kind and :data:`SEARCH_MEASURES` measure, the noisy
    systems against the noiseless ones of the same seed set: ``compare_measure``'s difference
    noisy - noiseless with its bootstrap interval over systems and permutation p (its ``basic``
    is the noiseless group, its ``learning`` the noisy one) and the verdict "supported" where
    noise raises it."""
    found = {}
    for kind in ("basic", "learning"):
        for name, num, den in SEARCH_MEASURES:
            m = compare_measure(
                name,
                _column(reference, kind, num),
                _column(noisy, kind, num),
                None if den is None else _column(reference, kind, den),
                None if den is None else _column(noisy, kind, den),
            )
            found[f"{kind}: {name}"] = m.to_json()
    return found


@dataclass
class NoiseStudy(Result):
    """The noise study's result (``summary.json`` of ``recipes/massspring_noise.py``): the
    settings, per level the wave test, per level and seed set the mechanism test and claim (e)
    (:func:`~neurobody.experiments.exploration.exploration_claims`' ``mechanism`` and ``e``), the
    search against the first level (:func:`search_against_noiseless`; none for the first level)
    and the per-system summaries, and the exploration's timing."""

    settings: dict[str, Any]
    config: dict[str, Any]
    waves: list[dict[str, Any]]
    cells: list[dict[str, Any]]
    #: the exploration's size and speed (None in a study run one batch per level and seed set)
    exploration: dict[str, Any] | None = None
    wall_s: float = 0.0


def noise_study(settings: NoiseSettings, out: Path, stepping: Stepping = DEFAULT_STEPPING) -> NoiseStudy:
    """The study: :func:`wave_tests`, then :func:`explore_levels` (the run in ``out / "run"``),
    each level and seed set judged by the mechanism test and claim (e), and each level's search
    against the first level's of the same seed set (:func:`search_against_noiseless`)."""
    s, out = settings, Path(out)
    start = time.perf_counter()
    config = PRESETS[s.preset]()
    waves = wave_tests(config, s, stepping)
    for w in waves:
        log.info(
            "level %g: waves hold %s, runs ending on a wave %.2f", w["level"], w["waves_hold"], w["ended_on_a_wave"]
        )
    systems, timing = explore_levels(config, s, out / "run", stepping)
    cells = []
    for (level, k), found in systems.items():
        claims = exploration_claims(found)
        reference = systems[s.levels[0], k]
        cells.append(
            {
                "level": level,
                "seed_set": k,
                "mechanism": claims["mechanism"],
                "e": claims["e"],
                "search": search_against_noiseless(reference, found) if level != s.levels[0] else None,
                "systems": found,
            }
        )
        log.info(
            "level %g, seed set %d: mechanism %s, (e) %s",
            level,
            k,
            claims["mechanism"]["verdict"],
            claims["e"]["verdict"],
        )
    return NoiseStudy(
        settings=dataclasses.asdict(s),
        config=config.summary(),
        waves=waves,
        cells=cells,
        exploration=timing,
        wall_s=time.perf_counter() - start,
    )


def _show(i: dict, digits: int = 3) -> str:
    return f"{i['value']:.{digits}f} [{i['low']:.{digits}f}, {i['high']:.{digits}f}]"


def _difference(m: dict) -> str:
    return f"{_show(m['difference'])}, p = {m['p_value']:.3f}"


def statistics_table(study: NoiseStudy) -> str:
    """The study as Markdown: the wave test per level, then per level and seed set the mechanism
    test, claim (e)'s judged measures (learning - basic) and the search against no noise (noise
    - none, per kind), each with its 95% interval over systems."""
    lines = [
        "| level | waves hold | grid runs ending on a wave | runs per wave | ending on any pattern |",
        "| --- | --- | --- | --- | --- |",
    ]
    for w in study.waves:
        lines.append(
            f"| {w['level']:g} | {w['waves_hold']} | {w['ended_on_a_wave']:.2f} | {w['runs_per_wave']}"
            f" | {w['ended_on_a_pattern']:.2f} |"
        )
    lines += [
        "",
        "| level | seed set | mechanism (criteria met) | basic exploring | time in quadrant A, learning - basic"
        " | (e) A-visit residence, learning - basic | (e) share of visits E >= 0.9, learning - basic"
        " | best E in a visit, learning - basic | (e) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for c in study.cells:
        m, e = c["mechanism"], c["e"]["measures"]
        explore = m["basic_exploring"]
        lines.append(
            f"| {c['level']:g} | {c['seed_set']} | {m['verdict']} ({m['criteria_met']}/4)"
            f" | {explore['count']}/{explore['systems']} | {_difference(e['time in quadrant A'])}"
            f" | {_difference(e['A-visit residence'])}"
            f" | {_difference(e['share of visits reaching E >= 0.9'])} | {_difference(e['best E in a visit'])}"
            f" | {c['e']['verdict']} |"
        )
    names = [f"{k}: {n}" for k in ("basic", "learning") for n, _, _ in SEARCH_MEASURES]
    lines += ["", "| level | seed set | " + " | ".join(f"{n}, noise - none" for n in names) + " |"]
    lines.append("| --- | --- |" + " --- |" * len(names))
    for c in study.cells:
        if c["search"] is not None:
            cells = [f"{_difference(c['search'][n])}: {c['search'][n]['verdict']}" for n in names]
            lines.append(f"| {c['level']:g} | {c['seed_set']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot_noise_study(study: NoiseStudy, path: Path) -> None:
    """:func:`~neurobody.analysis.plotting_noise.plot_noise_levels` of the time in quadrant A, the
    A-visit residence, the best E in a visit and the share of visits reaching E >= 0.9, basic and
    learning, one point per seed set (later sets lighter)."""
    levels = list(study.settings["levels"])
    sets = list(study.settings["seed_sets"])
    cell = {(c["level"], c["seed_set"]): c for c in study.cells}
    panels = {}
    for name in ("time in quadrant A", "A-visit residence", "best E in a visit", "share of visits reaching E >= 0.9"):
        panels[name] = {
            kind: [
                [tuple(cell[lv, k]["e"]["measures"][name][kind][q] for q in ("value", "low", "high")) for k in sets]
                for lv in levels
            ]
            for kind in ("basic", "learning")
        }
    st = study.settings
    listed = ", ".join(map(str, st["seed_sets"]))
    title = (
        f"{st['seeds']} + {st['seeds']} systems x {st['periods']:g} periods on each seed set ({listed}; later ones"
        f" lighter), noise correlation time {st['tau']:g} s"
    )
    plot_noise_levels(levels, panels, path, title)
