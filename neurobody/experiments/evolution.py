"""An evolutionary baseline on the robots: CMA-ES tunes by hand-tunable parameters of the paper's
architecture what the exploration (:mod:`neurobody.experiments.robots`) finds by itself, and the
two searches are compared at equal simulated time (Shim & Husbands 2015, section 5: the process
"is akin to evolutionary search").

What CMA-ES tunes (:data:`~neurobody.experiments.episodes.MODES`), for a robot whose muscles come
in antagonistic pairs (muscles ``2i`` and ``2i + 1``, each pair's extensor in antiphase with its
flexor, as :func:`~neurobody.experiments.robot_registry.pair_phases` sets the hand-set gaits):

* ``"open_loop"``: the CPGs' phase offsets with the sensory loop cut (``hold_pattern = True``, the
  mechanism of :func:`~neurobody.experiments.robot_engine.calibrate`'s hand-set gait), so the pattern
  is held for the whole episode: one phase per pair after the first (``pairs - 1`` numbers);
* ``"closed_loop"``: the full architecture running (the CPGs entrained by their muscles, eq 4)
  with its initial CPG phases (the same ``pairs - 1`` numbers) and the reflex weights a designer
  would set, each pair's homosynaptic Ia and II weights of eq 17 (shared by flexor and
  extensor, ``2 pairs`` numbers within :attr:`EvolutionSettings.weight_range`).

Both hold mu at 0 and learn nothing (``fixed_mu = 0``, ``learning = 0``): each candidate is a fixed
controller, evaluated for one episode of :attr:`EvolutionSettings.episode_periods` CPG periods.
Its fitness is eqs (24)-(25)'s performance at steady state on the exploration's scale: ``E =
speed_scale * |net centre-of-mass displacement| / time`` over the episode's second half, in whole
periods (the speed over a window, as the low-passed ``v_bar`` of eq 24 is once a gait has
settled), with the same ``speed_scale`` as the exploration, so E = 1 is the hand-set gait.

Candidates are batch elements of one :class:`~neurobody.simulator.Simulator` run (one
:class:`~bodies.mujoco.MujocoBody` batch): ``seeds`` independent CMA-ES runs share every
generation's batch (``seeds x population`` elements). A seed's budget counts every episode it ran;
:func:`evolution_study` compares the best-so-far E against that simulated time with the
exploration's, for each system over its own simulated time: the best E reached, the time to reach
each of :attr:`EvolutionSettings.thresholds`, and the number of distinct gaits found (the limb
phase patterns of the candidates with E >= :attr:`EvolutionSettings.good`, or of the
exploration's stable visits whose highest E is as high, clustered on the torus with
:func:`~neurobody.analysis.phase_space.cluster_points`).

The exploration side is a robot exploration's output folder (``summary.json`` and
``exploration/records``, :func:`~neurobody.experiments.robots.explore_robot`'s), run by
:func:`evolution_study` or loaded from a folder given to it (``ExplorationSource``).
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tensordict import TensorDict

from ..analysis.plotting_evolution import GaitPoints, SearchCurve, plot_search_comparison
from ..analysis.robot_stats import robot_visits
from ..analysis.search_comparison import performance_in_visits, search_summary
from .cli import add_settings_arguments, parse_study, recipe_parser, settings_from
from .episodes import MODES, EpisodeEvaluator, Episodes, SearchLayout
from .results import Result, unsaved
from .robot_engine import STEPPING, RobotSettings, calibrated_scale, check_stepping, one_thread, robot_config
from .robot_registry import Robot
from .robots import RobotExploration, explore_robot
from .runs import new_study

logger = logging.getLogger(__name__)

__all__ = [
    "GENERATIONS_LOG",
    "EvolutionSearch",
    "EvolutionSettings",
    "EvolutionStudy",
    "ExplorationSide",
    "evolution_main",
    "evolution_study",
    "evolve",
    "load_exploration",
    "plot_evolution_figure",
]

#: The file in a study's folder that keeps its CMA-ES generations, so that a killed study resumes.
GENERATIONS_LOG = "cma_es_generations.npz"


@dataclass(frozen=True)
class EvolutionSettings:
    """The sizes of the CMA-ES baseline.

    Attributes:
        seeds: independent CMA-ES runs (sharing each generation's batch).
        seed: the first run's seed (run s uses seed + s: its random start and CMA-ES's sampling).
        budget: simulated seconds per run, every episode counted (the last generation that would
            exceed it is not run).
        mode: one of :data:`MODES`.
        episode_periods: an episode's length in CPG periods (its fitness is measured over the
            second half, whole periods where it holds one).
        population: candidates per generation (``None``: CMA-ES's ``4 + 3 ln d``).
        sigma: CMA-ES's initial step (a quarter period of phase; a quarter of a weight's range).
        weight_range: the bounds of the closed loop's reflex weights (the basic system's is 1).
        thresholds: the performances whose first time of reach is reported.
        good: candidates (and visits) at or above this E count as gaits.
        gait_radius: gaits closer than this on the torus of limb phase differences (rad) are one.
        verify_periods: the best candidate of each run is measured again over an episode this long.
        tau: CPG time constant (s; ``None``: the robot's).
        control_steps: neural steps of 0.01 s per control step.
        every: record every this many neural steps (a multiple of control_steps).
        speed_scale: E per m/s (``None``: the exploration's, or 1 / the hand-set gait's speed).
        stepping: the neural steps, as :class:`~neurobody.experiments.robot_engine.RobotSettings`'.
    """

    seeds: int = 8
    seed: int = 0
    budget: float = 1000.0
    mode: str = "open_loop"
    episode_periods: float = 8.0
    population: int | None = None
    sigma: float = 0.25
    weight_range: tuple[float, float] = (-1.0, 3.0)
    thresholds: tuple[float, ...] = (0.5, 0.8)
    good: float = 0.5
    gait_radius: float = 0.5
    verify_periods: float = 12.0
    tau: float | None = None
    control_steps: int = 2
    every: int = 10
    speed_scale: float | None = None
    stepping: str = "fused"

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        check_stepping(self.stepping)
        if self.seeds < 1:
            raise ValueError(f"seeds must be >= 1, got {self.seeds}")
        if self.population is not None and self.population < 2:
            raise ValueError(f"population must be >= 2, got {self.population}")
        for name in ("budget", "episode_periods", "sigma", "gait_radius", "verify_periods"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        low, high = self.weight_range
        if not low < high:
            raise ValueError(f"weight_range must be (low, high) with low < high, got {self.weight_range}")
        if self.every % self.control_steps:
            raise ValueError("every must be a multiple of control_steps")


@dataclass
class EvolutionSearch:
    """Every episode of :func:`evolve`, in the order each run asked for its candidates.

    Attributes:
        e: the fitness of each run's episodes ``[S, G * P]``.
        limbs: their limb phase differences ``[S, G * P, L - 1]`` (rad).
        vectors: their CMA-ES vectors ``[S, G * P, d]``.
        episode_s: an episode's simulated seconds.
        population: candidates per generation ``P``; ``generations`` ``G``.
        best: each run's best candidate in words (:meth:`SearchLayout.describe`) with its E.
        verified_e: each run's best candidate measured again over ``verify_periods`` periods.
        wall_s: wall-clock seconds of the search.
    """

    e: np.ndarray
    limbs: np.ndarray
    vectors: np.ndarray
    episode_s: float
    population: int
    generations: int
    best: list[dict[str, Any]]
    verified_e: list[float]
    wall_s: float

    @property
    def times(self) -> np.ndarray:
        """The simulated time each episode ends at, its run's episodes counted one after another."""
        return self.episode_s * np.arange(1, self.e.shape[1] + 1)


def _cma(layout: SearchLayout, settings: EvolutionSettings, run: int):
    from cmaes import CMA

    start = layout.start(np.random.default_rng(settings.seed + run))
    bounds = layout.bounds()
    # cmaes needs two dimensions; a one-number search carries a dummy coordinate
    if layout.dims == 1:
        start, bounds = np.append(start, 0.5), np.vstack([bounds, [0.0, 1.0]])
    return CMA(
        mean=start, sigma=settings.sigma, bounds=bounds, seed=settings.seed + run, population_size=settings.population
    )


def evolve(
    robot: Robot, settings: EvolutionSettings, speed_scale: float, progress: bool = True, log: Path | None = None
) -> EvolutionSearch:
    """``settings.seeds`` CMA-ES runs on ``robot``, each maximising the episode E of
    :class:`EpisodeEvaluator` within ``settings.budget`` simulated seconds; every generation of
    every run is one batch.

    With ``log`` (an ``.npz`` file) every generation's episodes are saved there as it ends, and
    the generations already there are not evaluated again: their candidates are asked anew
    (CMA-ES is seeded, so they must be those saved) and told the saved E, so a search killed part
    way goes on where it stopped, with the same numbers.

    Raises:
        ValueError: the budget holds no generation, or ``log`` holds candidates another search
            asked (other settings or seeds).
    """
    s = settings
    started = time.perf_counter()
    tau = robot.time_constant(s.tau)
    n = len(robot.gait_phases)
    layout = SearchLayout.of(n, s.mode, s.weight_range)
    if layout.pairs < 2:
        raise ValueError(f"{robot.name}: CMA-ES needs at least two muscle pairs, got {layout.pairs}")
    runs = [_cma(layout, s, r) for r in range(s.seeds)]
    population = runs[0].population_size
    period = robot_config(tau).period
    evaluator = EpisodeEvaluator(
        robot, s.seeds * population, s.mode, tau, speed_scale, s.episode_periods, s.control_steps, s.every, s.stepping
    )
    generations = int(s.budget // (population * evaluator.duration))
    if generations < 1:
        evaluator.close()
        raise ValueError(
            f"a budget of {s.budget} s holds no generation of {population} episodes of {evaluator.duration:g} s"
            f" ({s.episode_periods} periods of {period:.3g} s): raise budget or lower population / episode_periods"
        )
    e, limbs, vectors = [], [], []
    saved = dict(np.load(log)) if log is not None and log.is_file() else {"e": [], "limbs": [], "vectors": []}
    for g in range(generations):
        asks = np.array([[opt.ask() for _ in range(population)] for opt in runs])
        x = asks[..., : layout.dims].reshape(-1, layout.dims)
        if g < len(saved["e"]):
            if not np.array_equal(saved["vectors"][g], asks[..., : layout.dims]):
                raise ValueError(f"{log} holds generations of another search (other settings or seeds)")
            out = Episodes(e=torch.from_numpy(saved["e"][g]).flatten(), limbs=torch.from_numpy(saved["limbs"][g]))
        else:
            out = evaluator(layout.phases(x), layout.reflex_weights(x))
        fitness = torch.nan_to_num(out.e, nan=-math.inf).reshape(s.seeds, population).numpy()
        for opt, a, f in zip(runs, asks, fitness, strict=True):
            # cmaes minimises; a failed episode (NaN) is the worst, not an optimum
            opt.tell([(xi, -float(fi) if math.isfinite(fi) else 1e30) for xi, fi in zip(a, f, strict=True)])
        e.append(out.e.reshape(s.seeds, population).numpy())
        limbs.append(out.limbs.reshape(s.seeds, population, -1).numpy())
        vectors.append(asks[..., : layout.dims])
        if log is not None and g >= len(saved["e"]):
            _save_generations(log, {"e": e, "limbs": limbs, "vectors": vectors})
        if progress:
            logger.info(
                f"{robot.name} CMA-ES generation {g + 1}/{generations}: best E so far {np.nanmax(np.stack(e)):.3f}"
            )
    evaluator.close()
    e_all, limbs_all, vectors_all = (np.concatenate(v, axis=1) for v in (e, limbs, vectors))
    top = np.nanargmax(e_all, axis=1)
    best_x = vectors_all[np.arange(s.seeds), top]
    verifier = EpisodeEvaluator(
        robot, s.seeds, s.mode, tau, speed_scale, s.verify_periods, s.control_steps, s.every, s.stepping
    )
    verified = verifier(layout.phases(best_x), layout.reflex_weights(best_x)).e.tolist()
    verifier.close()
    best = [
        {"E": float(e_all[r, top[r]]), "episode": int(top[r]), **layout.describe(best_x[r])} for r in range(s.seeds)
    ]
    return EvolutionSearch(
        e=e_all,
        limbs=limbs_all,
        vectors=vectors_all,
        episode_s=evaluator.duration,
        population=population,
        generations=generations,
        best=best,
        verified_e=verified,
        wall_s=time.perf_counter() - started,
    )


def _save_generations(log: Path, generations: dict[str, list[np.ndarray]]) -> None:
    """Replace ``log`` by the generations so far in one step (a kill leaves the old file or the new)."""
    tmp = log.with_name(log.name + ".tmp.npz")
    np.savez(tmp, **{k: np.stack(v) for k, v in generations.items()})
    os.replace(tmp, log)


# -- the exploration's side ------------------------------------------------------------------------
@dataclass
class ExplorationSide:
    """A robot exploration loaded from its output folder: its summary and records."""

    folder: Path
    summary: RobotExploration
    records: TensorDict

    def members(self, kind: str) -> list[int]:
        """The batch indices of ``"basic"`` or ``"learning"`` systems (basic first, as in robots)."""
        half = len(self.summary.seeds["basic"])
        return list(range(half)) if kind == "basic" else list(range(half, half + len(self.summary.seeds["learning"])))


def load_exploration(folder: str | Path) -> ExplorationSide:
    """The robot exploration saved in ``folder`` (its ``summary.json`` and ``exploration/records``)."""
    folder = Path(folder)
    summary, records = folder / "summary.json", folder / "exploration" / "records"
    for p in (summary, records):
        if not p.exists():
            raise FileNotFoundError(f"{folder} is not a robot exploration's output folder: {p} is missing")
    return ExplorationSide(folder, RobotExploration.load(summary), TensorDict.load_memmap(str(records)))


@dataclass
class EvolutionStudy(Result):
    """The CMA-ES baseline against the exploration (``summary.json`` of the evolve recipes).

    ``cma_es``, ``exploration_basic`` and ``exploration_learning`` (and the ``_any_time`` variants,
    which count the exploration's E outside its stable visits too) each hold, per run (a CMA-ES
    seed, an exploring system): the best E within the budget, the simulated time to reach each
    threshold (``None``: not reached), the distinct gaits at or above ``settings["good"]`` and
    among the runs' best ones. ``figures`` (not saved) holds the curves
    :func:`plot_evolution_figure` draws and every CMA-ES episode (``episodes``: E, limb phases and
    CMA-ES vectors, in each run's order; the recipes save it as ``cma_es_episodes.npz``)."""

    robot: str
    mode: str
    budget_s: float
    episode_s: float
    episodes_per_run: int
    population: int
    generations: int
    dims: int
    speed_scale: float
    tau: float
    period_T_s: float
    exploration_folder: str
    exploration_ran_here: bool
    exploration_simulated_time_s: float
    cma_es: dict[str, Any]
    cma_es_best: list[dict[str, Any]]
    cma_es_best_verified_E: list[float]
    exploration_basic: dict[str, Any]
    exploration_learning: dict[str, Any]
    exploration_basic_any_time: dict[str, Any]
    exploration_learning_any_time: dict[str, Any]
    cma_es_wall_s: float
    exploration_wall_s: float | None
    settings: dict[str, Any]
    figures: dict[str, Any] | None = unsaved()


def evolution_study(
    robot: Robot,
    settings: EvolutionSettings,
    out: Path,
    exploration: str | Path | RobotSettings,
    progress: bool = True,
) -> EvolutionStudy:
    """CMA-ES on ``robot`` against its exploration at equal simulated time.

    Args:
        robot: the robot.
        settings: the CMA-ES sizes.
        out: the output folder (an exploration run here goes to ``out / "exploration"``).
        exploration: a robot exploration's output folder to load, or the
            :class:`~neurobody.experiments.robot_engine.RobotSettings` of one to run first (its tau,
            control steps and speed scale are the CMA-ES's then).
        progress: print each generation.

    Called again on the ``out`` of a study killed part way, it goes on where it stopped: an
    exploration run here is resumed (or loaded, once complete), and the CMA-ES generations saved
    in ``out /`` :data:`GENERATIONS_LOG` are not evaluated again.
    """
    s, out = settings, Path(out)
    exploration_wall = None
    if isinstance(exploration, RobotSettings) and not (out / "exploration" / "summary.json").is_file():
        tau = robot.time_constant(s.tau)
        scale, _ = calibrated_scale(robot, tau, s.control_steps, s.speed_scale)
        started = time.perf_counter()
        folder = out / "exploration"
        ran = explore_robot(
            robot,
            RobotSettings(
                **(asdict(exploration) | {"tau": tau, "control_steps": s.control_steps, "speed_scale": scale})
            ),
            folder,
        )
        ran.save(folder / "summary.json")
        exploration_wall = time.perf_counter() - started
    else:
        folder = out / "exploration" if isinstance(exploration, RobotSettings) else Path(exploration)
    side = load_exploration(folder)
    ex = side.summary
    # the exploration's records up to the budget (a longer exploration is compared over its start)
    side.records = side.records[:, : int((side.records["time"][0] <= s.budget + 1e-9).sum())]
    if s.budget > ex.simulated_time_s + 1e-6:
        raise ValueError(
            f"settings.budget {s.budget:g} s exceeds the exploration's {ex.simulated_time_s:g} s: the searches are"
            " compared at equal simulated time"
        )
    if s.tau is not None and not math.isclose(s.tau, ex.tau):
        raise ValueError(f"settings.tau {s.tau} differs from the exploration's {ex.tau}: the searches must share it")
    if not math.isclose(ex.control_step_s, ex.dt * s.control_steps):
        raise ValueError(
            f"settings.control_steps {s.control_steps} gives a control step of {ex.dt * s.control_steps:g} s, the"
            f" exploration's is {ex.control_step_s:g} s: the searches must share it"
        )
    scale = s.speed_scale or ex.speed_scale
    search = evolve(robot, EvolutionSettings(**(asdict(s) | {"tau": ex.tau})), scale, progress, out / GENERATIONS_LOG)
    runs = s.seeds
    cma_times = [search.times] * runs
    cma_best = [np.maximum.accumulate(np.nan_to_num(v, nan=-np.inf)) for v in search.e]
    cma_gaits = [(r, tuple(search.limbs[r, k])) for r in range(runs) for k in np.flatnonzero(search.e[r] >= s.good)]
    top = np.nanargmax(search.e, axis=1)
    cma = search_summary(
        cma_times,
        cma_best,
        cma_gaits,
        [tuple(search.limbs[r, top[r]]) for r in range(runs)],
        s.thresholds,
        s.gait_radius,
    )

    # the stays Figures 11-12 count: mu < 0.001 for at least one period
    visits = robot_visits(side.records, robot.limb_muscles, ex.period_T_s)
    found = [(v.system, v.phi, v.max_e) for vs in visits for v in vs]
    gaits = [g for g in found if g[2] >= s.good]
    kinds: dict[str, dict[str, Any]] = {}
    curves_of: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for in_visits in (True, False):
        e, t = performance_in_visits(side.records, visits if in_visits else None)
        for kind in ("basic", "learning"):
            members = side.members(kind)
            best = [np.maximum.accumulate(e[b]) for b in members]
            mine = [(members.index(b), p) for b, p, _ in gaits if b in members]
            tops = [max(visits[b], key=lambda v: v.max_e, default=None) for b in members]
            top_gaits = [None if v is None else v.phi for v in tops]
            key = kind if in_visits else f"{kind}_any_time"
            kinds[key] = search_summary([t] * len(members), best, mine, top_gaits, s.thresholds, s.gait_radius)
            curves_of[key] = (t, np.stack(best))
    figures = {
        "robot": robot.name,
        "mode": s.mode,
        "budget": s.budget,
        "thresholds": s.thresholds,
        "cma": (search.times, np.stack(cma_best)),
        "exploration": curves_of,
        "cma_gaits": (search.limbs[search.e >= s.good], search.e[search.e >= s.good]),
        "exploration_gaits": (np.array([p for _, p, _ in gaits]), np.array([m for *_, m in gaits])),
        "limb_names": robot.limb_names,
        "episodes": {"e": search.e, "limbs": search.limbs, "vectors": search.vectors},
    }
    return EvolutionStudy(
        robot=robot.name,
        mode=s.mode,
        budget_s=s.budget,
        episode_s=search.episode_s,
        episodes_per_run=int(search.e.shape[1]),
        population=search.population,
        generations=search.generations,
        dims=SearchLayout.of(len(robot.gait_phases), s.mode, s.weight_range).dims,
        speed_scale=scale,
        tau=ex.tau,
        period_T_s=ex.period_T_s,
        exploration_folder=str(folder),
        exploration_ran_here=exploration_wall is not None,
        exploration_simulated_time_s=ex.simulated_time_s,
        cma_es=cma,
        cma_es_best=search.best,
        cma_es_best_verified_E=search.verified_e,
        exploration_basic=kinds["basic"],
        exploration_learning=kinds["learning"],
        exploration_basic_any_time=kinds["basic_any_time"],
        exploration_learning_any_time=kinds["learning_any_time"],
        cma_es_wall_s=search.wall_s,
        exploration_wall_s=exploration_wall,
        settings=asdict(s),
        figures=figures,
    )


def plot_evolution_figure(result: EvolutionStudy, path: str | Path) -> None:
    """The comparison figure of an :func:`evolution_study` computed in this process."""
    if result.figures is None:
        raise ValueError("a loaded EvolutionStudy holds no curves: plot one computed in this process")
    f = result.figures
    ex = f["exploration"]
    curves = [
        SearchCurve(f"CMA-ES ({f['mode'].replace('_', ' ')}), {result.cma_es['runs']} seeds", *f["cma"], "tab:green"),
        SearchCurve(f"exploration, basic ({result.exploration_basic['runs']})", *ex["basic"], "tab:blue"),
        SearchCurve(f"exploration, learning ({result.exploration_learning['runs']})", *ex["learning"], "tab:red"),
        SearchCurve("basic, E at any time", *ex["basic_any_time"], "tab:blue", dotted=True),
        SearchCurve("learning, E at any time", *ex["learning_any_time"], "tab:red", dotted=True),
    ]
    gaits = [
        GaitPoints("CMA-ES", *f["cma_gaits"], "tab:green"),
        GaitPoints("exploration", *f["exploration_gaits"], "k"),
    ]
    title = (
        f"{f['robot']}: CMA-ES ({result.dims} numbers, episodes of {result.episode_s:g} s) against the exploration"
        f" at equal simulated time; E = 1: the hand-set gait"
    )
    plot_search_comparison(curves, gaits, f["budget"], f["thresholds"], f["limb_names"], path, title=title)


# -- the command line ------------------------------------------------------------------------------
#: what every evolve recipe's help ends with
EVOLVE_EPILOG = """\
CMA-ES runs with mu held at 0 and no learning, each candidate one batch element for an episode;
its best-so-far E is compared at equal simulated time with the exploration's (basic and learning
systems), with the same speed scale (E = 1: the robot's hand-set gait). The exploration is loaded
from a robot exploration's output folder (--exploration) or run first into OUT/exploration
(--exploration-seeds systems for --exploration-duration s, default the CMA-ES budget).

Outputs: evolution.png (best-so-far E against simulated time; the gaits found), summary.json
(neurobody.experiments.evolution.EvolutionStudy), and OUT/exploration when run here."""


def _parse(
    robot: Robot, argv: Sequence[str] | None, doc: str
) -> tuple[argparse.Namespace, bool, EvolutionSettings, str | RobotSettings]:
    p = recipe_parser(doc, f"runs/{robot.name}_evolve", EVOLVE_EPILOG)
    options = {"mode": {"choices": MODES}, "stepping": {"choices": list(STEPPING)}}
    options["budget"] = {"help": "simulated seconds per CMA-ES run, every episode counted (default: the exploration's)"}
    add_settings_arguments(p, EvolutionSettings, defaults={"budget": None}, options=options)
    g = p.add_argument_group("the exploration: loaded from --exploration, else run first into OUT/exploration")
    g.add_argument("--exploration", type=Path, default=None, help="a robot exploration's output folder to load")
    add_settings_arguments(
        g,
        RobotSettings,
        only=("seeds", "duration"),
        prefix="exploration",
        defaults={"seeds": 16, "duration": None},
        options={"duration": {"help": "its simulated seconds (default: --budget)"}},
    )
    add_settings_arguments(g, RobotSettings, only=("checkpoint", "window"))
    args, resume = parse_study(p, argv)
    if args.exploration is None and args.budget is None and args.exploration_duration is None:
        p.error("give --budget (or --exploration-duration), or --exploration to load one")
    try:
        if args.exploration is not None:
            budget = args.budget or load_exploration(args.exploration).summary.simulated_time_s
            exploration: str | RobotSettings = str(args.exploration)
        else:
            budget = args.budget or args.exploration_duration
            exploration = RobotSettings(
                seeds=args.exploration_seeds,
                duration=args.exploration_duration or budget,
                seed=args.seed,
                checkpoint=args.checkpoint,
                window=args.window,
                video=False,
                stepping=args.stepping,
            )
        settings = settings_from(args, EvolutionSettings, budget=budget)
    except (ValueError, FileNotFoundError) as err:
        p.error(str(err))
    return args, resume, settings, exploration


def evolution_main(robot: Robot, argv: Sequence[str] | None = None, doc: str | None = None) -> dict:
    """An evolve recipe: parse ``argv``, run :func:`evolution_study` into a new ``--out``, draw
    ``evolution.png``, save ``summary.json``; returns the summary."""
    args, resume, settings, exploration = _parse(robot, argv, doc or __doc__)
    out = args.out
    new_study(out, args, resume)
    one_thread()
    result = evolution_study(robot, settings, out, exploration)
    plot_evolution_figure(result, out / "evolution.png")
    result.save(out / "summary.json")
    np.savez_compressed(out / "cma_es_episodes.npz", **result.figures["episodes"])
    c, b, lr = result.cma_es, result.exploration_basic, result.exploration_learning
    logger.info(
        f"{robot.name}: CMA-ES ({settings.mode}, {settings.seeds} runs x {result.budget_s:g} s) best E median"
        f" {c['best_E_median']} (re-measured: {np.median(result.cma_es_best_verified_E):.3f}), exploration in"
        f" stable visits: basic {b['best_E_median']}, learning"
        f" {lr['best_E_median']}; distinct gaits (E >= {settings.good:g}): CMA-ES {c['gaits']['distinct']}, basic"
        f" {b['gaits']['distinct']}, learning {lr['gaits']['distinct']}; wrote {out}"
    )
    return result.to_json()
