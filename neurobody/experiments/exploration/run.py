"""The exploration run of both kinds of system, Figure 8's landscape deformation, and the whole
study (sections 4.3-4.4, Figures 6-9)."""

from __future__ import annotations

import csv
import time
from pathlib import Path

import numpy as np
import torch

from ...analysis import (
    LandscapeSequences,
    Visit,
    landscape_sequences,
    random_phases,
)
from ...architectures import PaperConfig
from ...blocks.constants import PERIOD
from ...blocks.performance import PAPER_CENTERS
from ...recording import Run
from ...simulator import Simulator
from ..claims import claim_f, claims_table
from ..massspring import massspring_circuit
from ..runs import DEFAULT_STEPPING, Stepping, reusable, run_batch
from .claims import exploration_claims, judge_run
from .settings import DEFAULT_SETTINGS, RECORD, WARMUP_PERIODS, ExplorationSettings, ExplorationStudy, kind_and_seed
from .statistics import pooled_kinds


# -- the exploration run ------------------------------------------------------------------------
def explore(
    config: PaperConfig,
    settings: ExplorationSettings,
    out: Path,
    stepping: Stepping = DEFAULT_STEPPING,
    copies: int = 1,
    resume: bool = False,
    label: str = "",
) -> tuple[Run, dict]:
    """Both kinds of system, ``settings.seeds`` each, as one batch: basic systems first; the run is
    saved in ``out``. Returns it and its timing.

    With ``copies`` > 1 the batch holds that many such blocks of ``2 * seeds`` systems one after
    the other (the same initial phases in each), and ``config``'s per-batch parameters have
    ``copies * 2 * seeds`` entries (a sweep's configurations in one batch); ``run.select`` takes
    one block out for :func:`analyse`. With ``resume`` a complete run of the same length and
    ``label`` (saved in its meta) already in ``out`` is loaded instead of run again, and an
    incomplete one is continued (:func:`~neurobody.experiments.runs.run_batch`)."""
    s = settings
    phases = random_phases(s.seeds, s.seed).repeat(2 * copies, 1)
    learning = torch.tensor([0.0] * s.seeds + [1.0] * s.seeds, dtype=torch.float64).repeat(copies)
    batch = len(learning)
    duration = s.periods * PERIOD
    if resume and (done := reusable(out, duration, label)) is not None:
        return done, {"systems": batch, "steps": done.steps, "reused": str(out)}
    circuit = massspring_circuit(config.with_(learning=learning), initial_phase=phases)
    sim = Simulator(circuit, config.dt, record=RECORD, every=s.every, **stepping.options())
    state = circuit.initial_state(batch)
    start = time.perf_counter()
    # a few steps first, so the compilation is timed apart from the stepping
    sim.run(state, sim.chunk * config.dt, progress=False)
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    if resume:
        run, how = run_batch(sim, state, duration, out, label)
    else:
        run, how = sim.run(state, duration, out_dir=out, meta={"label": label}), "ran"
    wall = time.perf_counter() - start
    timing = {
        "systems": batch,
        "steps": run.steps,
        "compile_s": compile_s,
        "wall_s": wall,
        "system_steps_per_s": batch * run.steps / wall,
        "us_per_batch_step": 1e6 * wall / max(run.steps, 1),
    }
    if how == "resumed":
        timing["resumed"] = str(out)  # the wall time is only the part left
    return run, timing


# -- Figure 8 -------------------------------------------------------------------------------------
def _figure8_once(config: PaperConfig, settings: ExplorationSettings, seed: int, stepping: Stepping):
    s = settings
    result = landscape_sequences(
        massspring_circuit,
        config,
        starts=[PAPER_CENTERS[0], None],
        rules=["same", "natural"],
        steps=s.fig8_steps,
        grid=s.fig8_grid,
        revolutions=s.fig8_revolutions,
        learn_periods=s.fig8_learn,
        seed=seed,
        simulator=stepping.options(),
    )
    half = s.fig8_revolutions * PERIOD / 2

    def describe(land) -> dict:
        return {
            "region_share": land.region_share(),
            "region_share_late": land.region_share(after=half),
            "converged_runs": int(land.converged().sum()),
            "converged_regions": land.converged_regions(),
            "attractors": land.attractors()[:4],
        }

    home = result.base.weights
    out = {
        "seed": seed,
        "base": describe(result.base),
        "sequences": {
            name: {
                "rule": rule,
                "steps": [
                    {
                        "pattern": st.pattern,
                        "held_phi": st.held_phi,
                        "max_abs_dw_from_homosynaptic": float((st.weights_after - home).abs().max()),
                        "max_abs_dw_this_step": float((st.weights_after - st.weights_before).abs().max()),
                        "weights": st.weights_after.tolist(),
                        **describe(st.landscape),
                    }
                    for st in seq
                ],
            }
            for name, rule, seq in zip(("A", "B"), result.rules, result.sequences, strict=True)
        },
    }
    return result, out


def figure8(
    config: PaperConfig, settings: ExplorationSettings, stepping: Stepping = DEFAULT_STEPPING
) -> tuple[LandscapeSequences, dict]:
    """Section 4.4's landscape deformation, ``settings.fig8_sequences`` times (grid seeds
    ``settings.seed * settings.fig8_sequences + k``): sequence A learns again and again for region
    A's centre held by hand (Figure 8A1-A2), sequence B each time for the pattern the system
    entrained to on the previous landscape (B1-B5), both from the basic landscape S. Returns the
    first seed's sequences (the figure) and every seed's numbers (``runs``, for claim (f))."""
    s = settings
    start = time.perf_counter()
    first, runs = None, []
    for k in range(s.fig8_sequences):
        # grid seeds of different study seeds never overlap: their (f) verdicts are independent
        result, out = _figure8_once(config, s, s.seed * s.fig8_sequences + k, stepping)
        first = first or result
        runs.append(out)
    summary = {
        "grid": s.fig8_grid,
        "revolutions": s.fig8_revolutions,
        "learn_periods": s.fig8_learn,
        "steps": s.fig8_steps,
        "sequences": s.fig8_sequences,
        "wall_s": time.perf_counter() - start,
        "runs": runs,
    }
    return first, summary


# -- the study ------------------------------------------------------------------------------------
def write_visits(visits: list[list[Visit]], seeds: int, path: Path) -> None:
    """Every visit, one row each (CSV)."""
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["kind", "seed", "start_s", "duration_s", "region", "max_E", "mean_E", "phi12", "phi13", "open"])
        for b, per in enumerate(visits):
            kind, seed = kind_and_seed(b, seeds)
            for v in per:
                out.writerow(
                    [kind, seed, f"{v.start:.2f}", f"{v.duration:.2f}", v.region, f"{v.max_e:.4f}", f"{v.mean_e:.4f}"]
                    + [f"{v.phi[0]:.4f}", f"{v.phi[1]:.4f}", v.open]
                )


def exploration_study(
    config: PaperConfig,
    out: Path,
    settings: ExplorationSettings = DEFAULT_SETTINGS,
    stepping: Stepping = DEFAULT_STEPPING,
    configuration: str = "working",
) -> ExplorationStudy:
    """The exploration of ``config`` (the run saved in ``out / "run"``, every visit in
    ``out / "visits.csv"``), its statistics, the mechanism's test, the claims (d) and (e), and with
    ``settings.figure8`` Figure 8 and claim (f). ``configuration`` names ``config`` in the result."""
    s, out = settings, Path(out)
    start = time.perf_counter()
    run, timing = explore(config, s, out / "run", stepping)
    systems, visits, data = judge_run(config, run, s.seeds, s.lock_check, stepping)
    kinds = pooled_kinds(visits, data, s.seeds)
    write_visits(visits, s.seeds, out / "visits.csv")
    study = ExplorationStudy(
        configuration=configuration,
        config=config.summary(),
        departures=config.departures(),
        periods=s.periods,
        seeds=s.seeds,
        seed=s.seed,
        every=s.every,
        warmup_periods=WARMUP_PERIODS,
        initial_phases=random_phases(s.seeds, s.seed).tolist(),
        lock_check_periods=s.lock_check,
        exploration=timing,
        systems=systems,
        kinds={k: v["json"] for k, v in kinds.items()},
        figure6_system=s.epoch_system if s.epoch_system is not None else int(np.argmax([len(v) for v in visits])),
        claims=exploration_claims(systems),
        visits=visits,
        data=data,
        pooled=kinds,
        note=config.departure_note(),
    )
    if s.figure8:
        study.landscapes, study.figure8 = figure8(config, s, stepping)
        study.claims["f"] = claim_f(study.figure8["runs"])
    study.table = claims_table(study.claims)
    study.wall_s = time.perf_counter() - start
    return study
