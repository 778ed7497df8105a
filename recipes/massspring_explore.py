"""Chaotic exploration of the mass-spring system, without and with reflex learning (sections 4.3-4.4,
Figures 6-9).

The basic system (homosynaptic unit reflex weights, learning off) and the system with reflex
learning (eqs 11-12) explore the paper's performance landscape (eqs 20-23: four Gaussians of
variance 0.4 with peaks A 1.0, B 0.8, C 0.6, D 0.4 at Figure 5's positions) through the
performance-driven bifurcation of eqs (8)-(10). ``--seeds`` systems of each kind start from
random phases (a seeded generator; seed ``i`` of both kinds starts from the same phases) and all
are stepped together as one batch (``PaperConfig.learning`` a 0/1 tensor per system).

A *visit* is a stretch of the stable regime (mu < 0.001), assigned to the quadrant A-D holding
most of its samples (:mod:`neurobody.analysis.visits`). The first two periods (before the first
phase measurement) are left out of the statistics.

Writes to ``--out``:

* ``fig6_epochs.png``: mu, E and E_d, z and the phases around a few visits of one system;
* ``fig7_basic_points.png``, ``fig7_learning_points.png``: the points visited in the stable
  regime, coloured by region; ``fig7_region_bars.png`` (visit duration and count per region),
  ``fig7_performance_histograms.png`` (visits per bin of their highest performance);
* ``fig9_{basic,learning}_points.png`` (visited points coloured by performance),
  ``fig9_{basic,learning}_maxima.png`` (the highest point of each visit) and
  ``fig9_{basic,learning}_zoom.png`` (the 3rd quadrant, region A, magnified);
* ``fig8_landscapes.png`` (unless ``--no-figure8``): the landscape deformation of section 4.4,
  one row per sequence (A: learning again and again for region A's centre, held by hand;
  B: learning for the pattern the system entrained to on the previous landscape), the basic
  landscape S first (:mod:`neurobody.analysis.landscape_learning`);
* ``run/`` (the streamed TensorDict logs, events and final state), ``visits.csv`` and
  ``summary.json``: per system kind and seed, visit counts and durations per region, residence,
  max E, the fraction of time in A, max |w|, whether exploration stopped for good (no exit after
  a last entry into the stable regime at least 100 periods, or a tenth of the run, before its
  end), whether the mechanism works at all (no basic system locked, all four regions visited, mu
  above 0.95 in every system, learning longer in A), the claims (d)-(f) of the reproduction with
  their numbers, wall times and system-steps per second.

    python recipes/massspring_explore.py                      # small default, a few minutes
    python recipes/massspring_explore.py --periods 4000 --seeds 4
    python recipes/massspring_explore.py --paper-scale        # > 1.2e5 periods: hours here
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import time
from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from massspring_landscape import add_stepping_arguments, complete_run, new_out_folder, stepping  # noqa: E402

from bodies.massspring import massspring_circuit  # noqa: E402
from neurobody.analysis import (  # noqa: E402
    REGIONS,
    LandscapeSequences,
    Visit,
    find_visits,
    landscape_sequences,
    performance_histograms,
    random_phases,
    region_statistics,
    residence,
    stable_points,
)
from neurobody.architectures import PaperConfig  # noqa: E402
from neurobody.architectures.paper import PRESETS, with_settings  # noqa: E402
from neurobody.blocks.constants import EPS_STABLE, PERIOD  # noqa: E402
from neurobody.blocks.performance import PAPER_CENTERS  # noqa: E402
from neurobody.plotting import (  # noqa: E402
    PI_TICKS,
    plot_epoch_time_course,
    plot_performance_histograms,
    plot_region_bars,
    plot_visits_map,
)
from neurobody.recording import Run  # noqa: E402
from neurobody.simulator import Simulator  # noqa: E402

RECORD = [
    "controller.mu",
    "controller.E_d",
    "controller.z",
    "performance.E",
    "performance.P",
    "phase.phi",
    "plasticity.w",
]
KINDS = ("basic", "learning")
#: the statistics leave out the start, before the phase monitor's first measurement
WARMUP_PERIODS = 2.0
#: a system is locked for good when it entered the stable regime for the last time at least this
#: many periods (or a tenth of the run, if shorter) before the end and never left again: a visit
#: still under way at the end is not a lock
LOCK_PERIODS = 100.0
#: the small default and the paper's scale (options left unset take these)
SMALL = {
    "periods": 400.0,
    "seeds": 2,
    "every": 20,
    "fig8_grid": 6,
    "fig8_revolutions": 40.0,
    "fig8_learn": 30.0,
    "fig8_steps": 2,
}
PAPER_SCALE = {
    "periods": 1.25e5,
    "seeds": 4,
    "every": 100,
    "fig8_grid": 20,
    "fig8_revolutions": 300.0,
    "fig8_learn": 100.0,
    "fig8_steps": 5,
}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/massspring_explore"), help="output folder (new)")
    p.add_argument("--periods", type=float, help=f"run length in CPG periods per system (default {SMALL['periods']:g})")
    p.add_argument("--seeds", type=int, help=f"systems of each kind (default {SMALL['seeds']})")
    p.add_argument("--seed", type=int, default=0, help="seed of the initial phases and of Figure 8's grid")
    p.add_argument("--dt", type=float, default=None, help="step (s); default: the configuration's (0.01)")
    p.add_argument("--every", type=int, help=f"sample the logs every this many steps (default {SMALL['every']})")
    p.add_argument(
        "--paper-scale",
        action="store_true",
        help="the paper's scale: 1.25e5 periods per system (> 1.2e5), 4 seeds of each kind, samples every 100"
        " steps (about 1.7 GB of logs), Figure 8 on a 20x20 grid for 300 revolutions, 5 steps. It takes hours"
        " here (about 0.3-0.4 ms per step of the 8-system batch on 2 cores: some 8-11 h for the exploration,"
        " an hour or more for Figure 8)",
    )
    g = p.add_argument_group("readings of the paper (PaperConfig fields; default: the exploring configuration)")
    g.add_argument(
        "--preset",
        choices=tuple(PRESETS),
        default="exploring",
        help="the configuration to start from: exploring (the default; departures that make the exploration work,"
        " see PaperConfig.exploring), working (every printed value, the readings that make the model move),"
        " printed (the model as printed; it does not work)",
    )
    g.add_argument("--printed", action="store_true", help="the same as --preset printed")
    g.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="FIELD=JSON",
        help="set any PaperConfig field, e.g. --set g=0.1 --set 'centers=[[-1.4,-1.3],[-1.9,1.5],[1.5,-1.9],[1.8,1.8]]'"
        " (repeatable; applied after the preset and before the options below)",
    )
    g.add_argument("--ib-sign", type=float, help="sign of S^Ib in eq (4) (working: -1, printed: +1)")
    g.add_argument("--ed-rule", choices=("text", "printed"), help="the reading of eq (10)")
    g.add_argument("--amplitude", choices=("rms", "abs"), help="the reading of eq (6)")
    g.add_argument("--phase-definition", choices=("angle", "timing"), help="the phase read-out")
    g.add_argument("--phase-offset", type=float, help="the angle read-out's offset (rad; default pi)")
    g.add_argument("--learning-target", choices=("alpha", "drive"), help="eq (11)'s target")
    g.add_argument(
        "--weight-bound",
        help="bound on each reflex weight row's norm (none: eq 11 as printed; exploring preset: 4)",
    )
    g.add_argument("--weight-decay", type=float, help="pull of the reflex weights towards the homosynaptic ones (1/s)")
    g.add_argument("--prestretch", type=float, help="anchor distance in rest lengths (working: 2, printed: 1)")
    g.add_argument(
        "--variance",
        type=float,
        help="sigma^2 of eq (20)'s Gaussians (the caption's 0.4; 0.2 reads 0.4 as the exponent's 2 sigma^2)",
    )
    f = p.add_argument_group("Figure 8 (landscape deformation by learning)")
    f.add_argument("--no-figure8", action="store_true", help="skip Figure 8")
    f.add_argument("--fig8-grid", type=int, help=f"grid points per axis (default {SMALL['fig8_grid']}; paper 20)")
    f.add_argument("--fig8-revolutions", type=float, help="landscape run length in periods (paper: > 300)")
    f.add_argument("--fig8-learn", type=float, help="learning time per step in periods")
    f.add_argument("--fig8-steps", type=int, help="learning steps per sequence (paper: 2 for A, 5 for B)")
    s = p.add_argument_group("stepping")
    add_stepping_arguments(s)
    s.add_argument("--epoch-system", type=int, help="the system of Figure 6 (default: the one with most visits)")
    args = p.parse_args(argv)
    preset = PAPER_SCALE if args.paper_scale else SMALL
    for key, value in preset.items():
        if getattr(args, key) is None:
            setattr(args, key, value)
    if args.seeds < 1 or args.fig8_steps < 1 or args.fig8_grid < 1 or args.every < 1:
        p.error("--seeds, --every, --fig8-grid and --fig8-steps must be >= 1")
    if args.periods <= WARMUP_PERIODS + 1:
        p.error(f"--periods must exceed {WARMUP_PERIODS + 1:g} (the statistics leave out the first {WARMUP_PERIODS:g})")
    return args


def make_config(args: argparse.Namespace) -> PaperConfig:
    """The chosen preset (``--preset``, or ``--printed``) with the readings given on the command line."""
    config = with_settings(PRESETS["printed" if args.printed else args.preset](), args.set)
    fields = (
        "ib_sign",
        "ed_rule",
        "amplitude",
        "phase_definition",
        "phase_offset",
        "learning_target",
        "prestretch",
        "variance",
        "weight_decay",
    )
    changes = {k: getattr(args, k) for k in fields if getattr(args, k) is not None}
    if args.weight_bound is not None:
        changes["weight_bound"] = None if args.weight_bound.lower() in ("none", "inf") else float(args.weight_bound)
    if args.dt is not None:
        changes["dt"] = args.dt
    return config.with_(**changes)


# -- the exploration run ------------------------------------------------------------------------
def explore(
    args: argparse.Namespace, config: PaperConfig, copies: int = 1, resume: bool = False, label: str = ""
) -> tuple[Run, dict]:
    """Both kinds of system, ``args.seeds`` each, as one batch: basic systems first.

    With ``copies`` > 1 the batch holds that many such blocks of ``2 * args.seeds`` systems one
    after the other (the same initial phases in each), and ``config``'s per-batch parameters
    have ``copies * 2 * args.seeds`` entries (a sweep's configurations in one batch);
    ``run.select`` takes one block out for :func:`analyse`. With ``resume`` a complete run of
    the same length and ``label`` (saved in its meta) already in ``args.out / "run"`` is loaded
    instead of run again."""
    phases = random_phases(args.seeds, args.seed).repeat(2 * copies, 1)
    learning = torch.tensor([0.0] * args.seeds + [1.0] * args.seeds, dtype=torch.float64).repeat(copies)
    batch = len(learning)
    steps = int(round(args.periods * PERIOD / config.dt))
    if resume and (done := complete_run(args.out / "run", steps, label)) is not None:
        return done, {"systems": batch, "steps": done.steps, "reused": str(args.out / "run")}
    circuit = massspring_circuit(config.with_(learning=learning), initial_phase=phases)
    sim = Simulator(circuit, config.dt, record=RECORD, every=args.every, **stepping(args))
    state = circuit.initial_state(batch)
    start = time.perf_counter()
    # a few steps first, so the compilation is timed apart from the stepping
    sim.run(state, sim.chunk * config.dt, progress=False)
    compile_s = time.perf_counter() - start
    start = time.perf_counter()
    run = sim.run(state, args.periods * PERIOD, out_dir=args.out / "run", meta={"label": label})
    wall = time.perf_counter() - start
    timing = {
        "systems": batch,
        "steps": run.steps,
        "compile_s": compile_s,
        "wall_s": wall,
        "system_steps_per_s": batch * run.steps / wall,
        "us_per_batch_step": 1e6 * wall / max(run.steps, 1),
    }
    return run, timing


def _kind_seed(b: int, seeds: int) -> tuple[str, int]:
    return KINDS[b // seeds], b % seeds


def _window(rec, i0: int) -> dict[str, torch.Tensor]:
    """The analysed part of the records (after the warm-up), as plain tensors ``[B, T(, d)]``."""
    return {
        "time": rec["time"][:, i0:],
        "mu": rec["controller", "mu"][:, i0:, 0],
        "E_d": rec["controller", "E_d"][:, i0:, 0],
        "z": rec["controller", "z"][:, i0:, 0],
        "E": rec["performance", "E"][:, i0:, 0],
        "phi": rec["phase", "phi"][:, i0:],
    }


def analyse(run: Run, seeds: int) -> tuple[list[dict], list[list[Visit]], dict[str, torch.Tensor]]:
    """Per system (sections 4.3-4.4): its visits to the stable regime (those begun after the
    warm-up), visit statistics per region, residence, the highest performance, the reflex
    weights' growth and whether exploration stopped for good.

    Returns the per-system summaries, the visits per system and the analysed records.
    """
    rec = run.records
    i0 = int((rec["time"][0] < WARMUP_PERIODS * PERIOD).sum())
    data = _window(rec, i0)
    sample_dt = float(data["time"][0, 1] - data["time"][0, 0])
    observed = data["time"].shape[1] * sample_dt
    w = rec["plasticity", "w"]
    enters, exits = run.events["controller.enter"], run.events["controller.exit"]
    summaries, visits = [], []
    for b in range(int(rec.batch_size[0])):
        kind, seed = _kind_seed(b, seeds)
        found = find_visits(data["time"][b], data["mu"][b], data["E"][b], data["phi"][b], system=b)
        vs = [v for v in found if v.start_index > 0]
        visits.append(vs)
        stats = region_statistics(vs, observed)
        res = residence(data["phi"][b], data["mu"][b], data["time"][b])
        t_in, t_out = enters.of(b).time, exits.of(b).time
        last_in = float(t_in.max()) if len(t_in) else None
        stable_at_end = last_in is not None and (len(t_out) == 0 or float(t_out.max()) < last_in)
        stopped = stable_at_end and run.t - last_in >= min(LOCK_PERIODS * PERIOD, 0.1 * run.t)
        summaries.append(
            {
                "kind": kind,
                "seed": seed,
                "visits": len(vs),
                "regions": {r: _stats_json(stats[r]) for r in REGIONS},
                "residence": {
                    r: {"fraction": res[r].fraction, "stable_fraction": res[r].stable_fraction} for r in REGIONS
                },
                "time_in_A_fraction": res["A"].fraction,
                "stable_time_fraction": float((data["mu"][b] < EPS_STABLE).double().mean()),
                "max_mu": float(data["mu"][b].max()),
                "time_mu_above_0.9_fraction": float((data["mu"][b] > 0.9).double().mean()),
                "max_E": float(data["E"][b].max()),
                "max_E_in_visits": max((v.max_e for v in vs), default=float("nan")),
                "visits_with_max_E_ge_0.9": sum(v.max_e >= 0.9 for v in vs),
                "max_abs_w": float(w[b].abs().max()),
                "final_max_abs_w": float(run.state["plasticity", "w"][b].abs().max()),
                "entries": len(t_in),
                "exits": len(t_out),
                "last_entry_s": last_in,
                "stable_at_end": stable_at_end,
                "stopped_for_good": stopped,
                "locked_fraction_of_run": (run.t - last_in) / run.t if stopped else 0.0,
            }
        )
    return summaries, visits, data


def _stats_json(s) -> dict:
    return {
        "count": s.count,
        "total_duration_s": s.total_duration,
        "mean_duration_s": s.mean_duration,
        "residence_fraction": s.residence_fraction,
    }


def pooled(kind_visits: Sequence[Visit], observed: float) -> dict:
    """The region statistics and performance histogram of all visits of one kind (Figure 7)."""
    stats = region_statistics(kind_visits, observed)
    hist = performance_histograms(kind_visits)
    return {
        "stats": stats,
        "histogram": hist,
        "json": {
            "visits": len(kind_visits),
            "observed_s": observed,
            "regions": {r: _stats_json(stats[r]) for r in REGIONS},
            "histogram": {
                "edges": hist.edges.tolist(),
                "counts": hist.counts.tolist(),
                "durations_s": hist.durations.tolist(),
            },
            "max_E_in_visits": max((v.max_e for v in kind_visits), default=float("nan")),
            "visits_with_max_E_ge_0.9": sum(v.max_e >= 0.9 for v in kind_visits),
        },
    }


def pooled_kinds(visits: list[list[Visit]], data: dict[str, torch.Tensor], seeds: int) -> dict[str, dict]:
    """:func:`pooled` for each kind of system, from :func:`analyse`'s visits and records."""
    observed = data["time"].shape[1] * float(data["time"][0, 1] - data["time"][0, 0])
    return {
        k: pooled([v for b, per in enumerate(visits) if b // seeds == i for v in per], observed * seeds)
        for i, k in enumerate(KINDS)
    }


# -- the claims -----------------------------------------------------------------------------------
def claim_d(basic: dict, systems: list[dict]) -> dict:
    """(d) without learning: visit counts in the order A > B > C > D (their performance), B and C
    hold most of the visit time, A more than D (section 4.3, Figure 7B,C); and the exploration goes
    on (no basic run locks for good)."""
    r = basic["json"]["regions"]
    counts = [r[x]["count"] for x in REGIONS]
    dur = {x: r[x]["total_duration_s"] for x in REGIONS}
    order = all(a > b for a, b in zip(counts, counts[1:], strict=False))
    bc = dur["B"] + dur["C"] > dur["A"] + dur["D"]
    a_over_d = dur["A"] > dur["D"]
    locked = [s["seed"] for s in systems if s["kind"] == "basic" and s["stopped_for_good"]]
    return {
        "visit_counts": dict(zip(REGIONS, counts, strict=True)),
        "visit_durations_s": dur,
        "counts_in_order_A_B_C_D": order,
        "B_plus_C_hold_most_visit_time": bc,
        "A_longer_than_D": a_over_d,
        "basic_seeds_locked_for_good": locked,
        "supported": order and bc and a_over_d and not locked,
    }


def mechanism_works(basic: dict, systems: list[dict]) -> dict:
    """Whether the paper's mechanism works at all (issue 8's test): no basic system locked for good,
    the basic systems' visits reach all four regions, mu rises above 0.95 in every system, and the
    learning systems spend more time in region A than the basic ones."""
    counts = {x: basic["json"]["regions"][x]["count"] for x in REGIONS}
    a_basic = [s["time_in_A_fraction"] for s in systems if s["kind"] == "basic"]
    a_learning = [s["time_in_A_fraction"] for s in systems if s["kind"] == "learning"]
    checks = {
        "no_basic_system_locked": not any(s["stopped_for_good"] for s in systems if s["kind"] == "basic"),
        "basic_visits_all_four_regions": all(c > 0 for c in counts.values()),
        "mu_above_0.95_in_every_system": all(s["max_mu"] > 0.95 for s in systems),
        "learning_more_time_in_A": sum(a_learning) / len(a_learning) > sum(a_basic) / len(a_basic),
    }
    return {
        **checks,
        "basic_visit_counts": counts,
        "max_mu": [s["max_mu"] for s in systems],
        "time_in_A_basic_mean": sum(a_basic) / len(a_basic),
        "time_in_A_learning_mean": sum(a_learning) / len(a_learning),
        "supported": all(checks.values()),
    }


def claim_e(basic: dict, learning: dict, systems: list[dict]) -> dict:
    """(e) with learning: longer in A (residence and mean visit duration) and visits reaching
    E >~ 0.9, which the basic system never reaches (section 4.4, Figures 7D-F and 9)."""
    rb, rl = basic["json"]["regions"]["A"], learning["json"]["regions"]["A"]
    max_b = max(s["max_E"] for s in systems if s["kind"] == "basic")
    max_l = max(s["max_E"] for s in systems if s["kind"] == "learning")
    longer = rl["residence_fraction"] > rb["residence_fraction"]
    mean_longer = (rl["mean_duration_s"] > rb["mean_duration_s"]) or (rb["count"] == 0 and rl["count"] > 0)
    high = max_l >= 0.9 > max_b
    return {
        "A_visit_residence_basic": rb["residence_fraction"],
        "A_visit_residence_learning": rl["residence_fraction"],
        "A_mean_visit_s_basic": rb["mean_duration_s"],
        "A_mean_visit_s_learning": rl["mean_duration_s"],
        "A_visits_basic": rb["count"],
        "A_visits_learning": rl["count"],
        "time_in_A_basic": [s["time_in_A_fraction"] for s in systems if s["kind"] == "basic"],
        "time_in_A_learning": [s["time_in_A_fraction"] for s in systems if s["kind"] == "learning"],
        "max_E_basic": max_b,
        "max_E_learning": max_l,
        "visits_E_ge_0.9_basic": basic["json"]["visits_with_max_E_ge_0.9"],
        "visits_E_ge_0.9_learning": learning["json"]["visits_with_max_E_ge_0.9"],
        "max_abs_w_learning": max(s["max_abs_w"] for s in systems if s["kind"] == "learning"),
        "stays_longer_in_A": longer and mean_longer,
        "reaches_E_0.9_only_with_learning": high,
        "supported": longer and mean_longer and high,
    }


def claim_f(fig8: dict) -> dict:
    """(f) Figure 8: learning for naturally selected stable patterns (sequence B) stabilises region
    A more than learning directly for A's unstable centre (sequence A). Measured by the share of
    the landscape's Poincare points in region A over the second half of the runs, and the runs
    converged in A, at each step."""
    seq = fig8["sequences"]
    a_share = {name: [st["region_share_late"]["A"] for st in s["steps"]] for name, s in seq.items()}
    a_conv = {name: [st["converged_regions"]["A"] for st in s["steps"]] for name, s in seq.items()}
    base = fig8["base"]["region_share_late"]["A"]
    fixed, natural = a_share["A"], a_share["B"]
    return {
        "A_share_basic": base,
        "A_share_per_step": a_share,
        "A_converged_runs_per_step": a_conv,
        "immediate_effect_of_learning_for_A": fixed[0] - base,
        "natural_path_beats_direct_at_last_step": natural[-1] > fixed[-1],
        "natural_path_best_beats_direct_best": max(natural) > max(fixed),
        "supported": natural[-1] > fixed[-1] and max(natural) > base,
    }


# -- Figure 8 -------------------------------------------------------------------------------------
def figure8(args: argparse.Namespace, config: PaperConfig) -> tuple[LandscapeSequences, dict]:
    """Section 4.4's landscape deformation: sequence A learns again and again for region A's
    centre held by hand (Figure 8A1-A2), sequence B each time for the pattern the system
    entrained to on the previous landscape (B1-B5), both from the basic landscape S."""
    start = time.perf_counter()
    result = landscape_sequences(
        massspring_circuit,
        config,
        starts=[PAPER_CENTERS[0], None],
        rules=["same", "natural"],
        steps=args.fig8_steps,
        grid=args.fig8_grid,
        revolutions=args.fig8_revolutions,
        learn_periods=args.fig8_learn,
        seed=args.seed,
        simulator=stepping(args),
        log=print,
    )
    wall = time.perf_counter() - start
    half = args.fig8_revolutions * PERIOD / 2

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
        "grid": args.fig8_grid,
        "revolutions": args.fig8_revolutions,
        "learn_periods": args.fig8_learn,
        "steps": args.fig8_steps,
        "wall_s": wall,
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


def plot_figure8(result: LandscapeSequences, path: Path, title: str) -> None:
    """Figure 8: the landscapes side by side, one row per sequence, the basic landscape S first;
    each panel is the density of Poincare points (Figure 4B) with the converged end points (x),
    the pattern learnt for at that step (red star) and the share of points in region A."""
    rows, cols = len(result.sequences), 1 + len(result.sequences[0])
    fig, axes = plt.subplots(rows, cols, figsize=(2.9 * cols, 2.9 * rows), squeeze=False)
    extent = (-math.pi, math.pi, -math.pi, math.pi)
    for r, (name, seq) in enumerate(zip("AB", result.sequences, strict=True)):
        panels = [("S", result.base, None)] + [(f"{name}{k + 1}", st.landscape, st.pattern) for k, st in enumerate(seq)]
        for c, (label, land, pattern) in enumerate(panels):
            ax = axes[r, c]
            dens = land.density().double().numpy()
            ax.imshow(np.log1p(dens.T), origin="lower", extent=extent, cmap="jet")
            ok = land.converged().numpy()
            fin = land.final.numpy()
            ax.scatter(fin[ok, 0], fin[ok, 1], s=14, c="w", marker="x", linewidths=0.8)
            if pattern is not None:
                ax.scatter([pattern[0]], [pattern[1]], s=90, c="r", marker="*", edgecolors="k", linewidths=0.5)
            ax.axhline(0, color="w", lw=0.5, ls="--")
            ax.axvline(0, color="w", lw=0.5, ls="--")
            ax.set_xticks(*PI_TICKS)
            ax.set_yticks(*PI_TICKS)
            ax.tick_params(labelsize=6)
            ax.set_xlabel("φ12 (rad)", fontsize=7)
            ax.set_ylabel("φ13 (rad)", fontsize=7)
            ax.set_title(f"{label}: share of A (2nd half) {land.region_share(land.duration / 2)['A']:.2f}", fontsize=8)
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# -- figures 6, 7, 9 --------------------------------------------------------------------------------
def _thin(points: np.ndarray, values: np.ndarray, most: int = 60000) -> tuple[np.ndarray, np.ndarray]:
    """At most ``most`` evenly spaced points, so the scatter plots stay light."""
    step = max(1, len(points) // most)
    return points[::step], values[::step]


def plot_epochs(
    args: argparse.Namespace, data: dict[str, torch.Tensor], visits: list[list[Visit]], path: Path, note: str = ""
) -> int:
    """Figure 6: a window around the first three visits of one system (at most 400 periods).
    Returns the system's index."""
    b = args.epoch_system if args.epoch_system is not None else int(np.argmax([len(v) for v in visits]))
    t = data["time"][b]
    vs = visits[b][:3]
    margin, longest = 4 * PERIOD, 400 * PERIOD
    t0 = max(float(t[0]), vs[0].start - margin) if vs else float(t[0])
    t1 = min(float(t[-1]), (vs[-1].end + margin) if vs else t0 + longest, t0 + longest)
    sel = (t >= t0) & (t <= t1)
    kind, seed = _kind_seed(b, args.seeds)
    plot_epoch_time_course(
        t[sel].numpy(),
        data["mu"][b][sel].numpy(),
        data["E"][b][sel].numpy(),
        data["E_d"][b][sel].numpy(),
        data["z"][b][sel].numpy(),
        data["phi"][b][sel].numpy(),
        path,
        title=f"Figure 6: epochs of chaotic search, {kind} system, seed {seed}\n{note}",
    )
    return b


def plot_maps(
    args: argparse.Namespace, data: dict[str, torch.Tensor], visits: list[list[Visit]], kind: str, note: str = ""
) -> None:
    """Figures 7A/D and 9 for one kind of system (all its seeds pooled)."""
    k = KINDS.index(kind)
    rows = slice(k * args.seeds, (k + 1) * args.seeds)
    pts, vals = stable_points(data["phi"][rows], data["mu"][rows], data["E"][rows])
    pts, vals = _thin(pts.numpy(), vals.numpy())
    vs = [v for per in visits[rows] for v in per]
    tag = f"{kind} system, {args.seeds} seed(s) x {args.periods:g} periods\n{note}"
    plot_visits_map(
        pts, args.out / f"fig7_{kind}_points.png", colour_by="region", title=f"Figure 7: stable points, {tag}"
    )
    plot_visits_map(
        pts, args.out / f"fig9_{kind}_points.png", values=vals, title=f"Figure 9: stable points by performance, {tag}"
    )
    plot_visits_map(vs, args.out / f"fig9_{kind}_maxima.png", title=f"Figure 9: the maximum of each visit, {tag}")
    plot_visits_map(
        pts,
        args.out / f"fig9_{kind}_zoom.png",
        values=vals,
        maxima=vs,
        extent=(-math.pi, 0.0, -math.pi, 0.0),
        title=f"Figure 9: 3rd quadrant (region A), {tag}",
    )


def write_visits(visits: list[list[Visit]], seeds: int, path: Path) -> None:
    """Every visit, one row each."""
    with open(path, "w", newline="") as f:
        out = csv.writer(f)
        out.writerow(["kind", "seed", "start_s", "duration_s", "region", "max_E", "mean_E", "phi12", "phi13", "open"])
        for b, per in enumerate(visits):
            kind, seed = _kind_seed(b, seeds)
            for v in per:
                out.writerow(
                    [kind, seed, f"{v.start:.2f}", f"{v.duration:.2f}", v.region, f"{v.max_e:.4f}", f"{v.mean_e:.4f}"]
                    + [f"{v.phi[0]:.4f}", f"{v.phi[1]:.4f}", v.open]
                )


def strict_json(x):
    """``x`` with NaN and infinities as ``None``, so ``summary.json`` is strict JSON."""
    if isinstance(x, dict):
        return {k: strict_json(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [strict_json(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    new_out_folder(args.out)
    config = make_config(args)
    start = time.perf_counter()
    run, timing = explore(args, config)
    systems, visits, data = analyse(run, args.seeds)
    kinds = pooled_kinds(visits, data, args.seeds)
    note = config.departure_note()
    epoch_system = plot_epochs(args, data, visits, args.out / "fig6_epochs.png", note)
    for kind in KINDS:
        plot_maps(args, data, visits, kind, note)
    tag = f"{args.seeds} seed(s) x {args.periods:g} periods per kind\n{note}"
    plot_region_bars(kinds["basic"]["stats"], kinds["learning"]["stats"], args.out / "fig7_region_bars.png", title=tag)
    plot_performance_histograms(
        kinds["basic"]["histogram"],
        kinds["learning"]["histogram"],
        args.out / "fig7_performance_histograms.png",
        title=tag,
    )
    write_visits(visits, args.seeds, args.out / "visits.csv")
    summary = {
        "configuration": "printed" if args.printed else args.preset,
        "config": config.summary(),
        "departures": config.departures(),
        "periods": args.periods,
        "seeds": args.seeds,
        "seed": args.seed,
        "every": args.every,
        "warmup_periods": WARMUP_PERIODS,
        "initial_phases": random_phases(args.seeds, args.seed).tolist(),
        "exploration": timing,
        "systems": systems,
        "kinds": {k: v["json"] for k, v in kinds.items()},
        "figure6_system": epoch_system,
        "claims": {
            "mechanism": mechanism_works(kinds["basic"], systems),
            "d": claim_d(kinds["basic"], systems),
            "e": claim_e(kinds["basic"], kinds["learning"], systems),
        },
    }
    if not args.no_figure8:
        result, summary["figure8"] = figure8(args, config)
        plot_figure8(
            result,
            args.out / "fig8_landscapes.png",
            f"Figure 8: {args.fig8_grid}x{args.fig8_grid} grid, {args.fig8_revolutions:g} revolutions,"
            f" learning {args.fig8_learn:g} periods per step; A: for region A's centre, B: natural patterns",
        )
        summary["claims"]["f"] = claim_f(summary["figure8"])
    summary["wall_s"] = time.perf_counter() - start
    (args.out / "summary.json").write_text(json.dumps(strict_json(summary), indent=1, default=float))
    print(
        f"exploration: compile {timing['compile_s']:.0f} s, run {timing['wall_s']:.0f} s,"
        f" {timing['system_steps_per_s']:.0f} system-steps/s ({timing['us_per_batch_step']:.0f} us per batch step)"
    )
    print(f"configuration: {summary['configuration']}")
    for name, claim in summary["claims"].items():
        label = "the mechanism (issue 8's test)" if name == "mechanism" else f"claim ({name})"
        print(f"{label}: {'supported' if claim['supported'] else 'not supported'}")
    print(f"wrote {args.out}/fig6-9 PNGs, visits.csv, summary.json")
    return summary


if __name__ == "__main__":
    main()
