"""E_d through a mass-spring exploration run: what the chaos scores and how low E_d is at each re-entry.

Reads the run folders that ``massspring_explore.py --out`` writes and prints, for their basic
systems (:mod:`neurobody.analysis.aspiration`):

* where the chaos is (the share of its samples near the in-phase point) and its score: the map's
  mean over the phases visited while mu > ``--mu-min``, on the run's own map and on every
  ``--map`` given (the chaos's phases do not depend on the map, so one run scores any), beside
  the stable waves' score P and ``E_d* = max P / G^-1(mu_c)`` (``--mu-c``, from
  ``massspring_lock.py``): over a long chaotic stretch E_d decays towards the chaos's score;
* the stretches outside the stable regime: their durations, E_d at the re-entry, and how many
  re-entries come with E_d below the run's ``E_d*`` (those can end on a wave for good);
* each basic system locked for good: E and E_d at its last entry, and where it ended.

    python recipes/massspring_aspiration.py runs/explore --map '0.5:[[-1.4,-1.3],[-0.76,2.06],[2.03,-0.82],[1.8,1.8]]'
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import torch

from neurobody.analysis.aspiration import chaos_score, unstable_stretches
from neurobody.analysis.lock import g_inverse
from neurobody.architectures.paper import EXPLORING_WAVES
from neurobody.blocks.constants import PERIOD
from neurobody.blocks.performance import landscape
from neurobody.experiments.exploration import WARMUP_PERIODS
from neurobody.recording import Run

#: the chaos's samples counted as near the in-phase point (0, 0) lie within this on both axes (rad)
IN_PHASE_RADIUS = 0.8


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("runs", nargs="+", type=Path, help="output folders of massspring_explore.py")
    p.add_argument(
        "--map",
        action="append",
        default=[],
        metavar="VARIANCE:CENTERS",
        help="another map to score the chaos on: sigma^2 and the centres as JSON (the run's heights); repeatable",
    )
    p.add_argument("--mu-min", type=float, default=0.9, help="the samples scored as chaos have mu above this")
    p.add_argument("--mu-c", type=float, default=0.8, help="the mu at which the waves are left (massspring_lock.py)")
    p.add_argument(
        "--waves", default=json.dumps(EXPLORING_WAVES), help="the stable waves as JSON [[phi12, phi13], ...]"
    )
    args = p.parse_args(argv)
    try:
        args.maps = [_parse_map(m) for m in args.map]
        args.wave_points = torch.tensor(json.loads(args.waves), dtype=torch.float64).reshape(-1, 2)
    except ValueError as err:
        p.error(str(err))
    return args


def _parse_map(text: str) -> tuple[float, torch.Tensor]:
    variance, sep, centers = text.partition(":")
    if not sep:
        raise ValueError(f"a --map must read VARIANCE:CENTERS_JSON, got {text!r}")
    return float(variance), torch.tensor(json.loads(centers), dtype=torch.float64)


def _quantiles(values: list[float], digits: int) -> str:
    q = torch.quantile(torch.tensor(values, dtype=torch.float64), torch.tensor([0.1, 0.5, 0.9], dtype=torch.float64))
    return "/".join(f"{x:.{digits}f}" for x in q.tolist())


def report(folder: Path, args: argparse.Namespace) -> dict:
    """The numbers of one run folder (printed, and returned as a dict)."""
    summary = json.loads((folder / "summary.json").read_text())
    config = summary["config"]
    rec = Run.load(folder / "run").records
    time = rec["time"][0].clone()
    keep = time >= WARMUP_PERIODS * PERIOD
    basic = [b for b, s in enumerate(summary["systems"]) if s["kind"] == "basic"]
    mu = rec["controller", "mu"][basic, :, 0].clone()[:, keep]
    e_d = rec["controller", "E_d"][basic, :, 0].clone()[:, keep]
    e = rec["performance", "E"][basic, :, 0].clone()[:, keep]
    phi = rec["phase", "phi"][basic].clone()[:, keep]
    time = time[keep]
    heights = torch.tensor(config["heights"], dtype=torch.float64)
    ratio_c = float(g_inverse(args.mu_c))
    out = {"run": str(folder), "maps": []}
    maps = [("the run's map", float(config["variance"]), torch.tensor(config["centers"], dtype=torch.float64))]
    maps += [(f"--map {v:g}", v, c) for v, c in args.maps]
    if bad := [label for label, _, c in maps if c.shape != (len(heights), 2)]:
        raise SystemExit(
            f"{bad}: a map needs {len(heights)} centres [[phi12, phi13], ...], one per height of the run's map"
        )
    chaotic = phi[mu > args.mu_min]
    near = float((chaotic.abs() < IN_PHASE_RADIUS).all(dim=-1).double().mean()) if len(chaotic) else math.nan
    out["near_in_phase"] = near
    print(
        f"{folder}: basic systems {len(basic)}, G^-1({args.mu_c:g}) = {ratio_c:.3f};"
        f" {near:.2f} of the chaos's samples within {IN_PHASE_RADIUS:g} rad of the in-phase point on both axes"
    )
    for label, variance, centers in maps:
        score, n = chaos_score(phi, mu, centers, heights, variance, args.mu_min)
        waves = landscape(args.wave_points, centers, heights, variance)
        top = float(waves.max())
        row = {"map": label, "variance": variance, "centers": centers.tolist(), "chaos_score": score, "samples": n}
        row |= {"wave_scores": waves.tolist(), "ratio": score / top, "ed_needed": top / ratio_c}
        out["maps"].append(row)
        print(
            f"  {label} (sigma^2 {variance:g}): chaos (mu > {args.mu_min:g}, {n} samples) scores {score:.3f};"
            f" waves {'/'.join(f'{p:.3f}' for p in waves.tolist())}; chaos / wave {score / top:.2f}"
            f" (leaving needs > {1 / ratio_c:.2f}); E_d* {top / ratio_c:.3f}"
        )
    ed_needed = out["maps"][0]["ed_needed"]
    stretches = [s for b in range(len(basic)) for s in unstable_stretches(time, mu[b], e_d[b], e[b])]
    if stretches:
        low = sum(s.ed_entry < ed_needed for s in stretches)
        out["stretches"] = {"count": len(stretches), "reentries_below_ed_needed": low}
        print(
            f"  {len(stretches)} stretches outside the stable regime: duration (10/50/90%) "
            f"{_quantiles([s.duration for s in stretches], 0)} s, max {max(s.duration for s in stretches):.0f} s;"
            f" E_d at the exit {_quantiles([s.ed_exit for s in stretches], 3)}, at the re-entry"
            f" {_quantiles([s.ed_entry for s in stretches], 3)}; mean E {_quantiles([s.mean_e for s in stretches], 3)};"
            f" {low} re-entries with E_d < {ed_needed:.3f}"
        )
    out["locked"] = []
    for k, b in enumerate(basic):
        s = summary["systems"][b]
        if not s["stopped_for_good"]:
            continue
        i = min(int((time < s["last_entry_s"]).sum()), len(time) - 1)
        lock = {"seed": s["seed"], "entry_s": s["last_entry_s"], "E": float(e[k, i]), "E_d": float(e_d[k, i])}
        lock["final_phi"] = phi[k, -1].tolist()
        out["locked"].append(lock)
        print(
            f"  basic seed {s['seed']} locked at {s['last_entry_s']:.0f} s: E {lock['E']:.3f}, E_d {lock['E_d']:.3f};"
            f" ends at ({lock['final_phi'][0]:+.2f}, {lock['final_phi'][1]:+.2f})"
        )
    return out


def main(argv: list[str] | None = None) -> list[dict]:
    args = parse_args(argv)
    if not 0 < args.mu_c < 1 or not math.isfinite(args.mu_min):
        raise SystemExit(f"--mu-c must lie in (0, 1), got {args.mu_c}")
    return [report(folder, args) for folder in args.runs]


if __name__ == "__main__":
    main()
