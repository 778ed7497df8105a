"""Lock analysis of the mass-spring configurations: can the exploration ever leave a stable wave?

For each preset (:data:`neurobody.architectures.paper.PRESETS`): the two stable rotating waves
(a small landscape at mu = 0), their performance P on the configuration's map, the smallest mu
at which each wave is left (runs held at a ladder of fixed mu, started on the wave), and the
E_d a system sitting on the wave needs to leave it (E / E_d below G^-1(mu_c), eq 9)
(:mod:`neurobody.analysis.lock`). Writes ``lock.json`` and prints the table.

    python recipes/massspring_lock.py                            # authors_aspiration, exploring, working
    python recipes/massspring_lock.py --presets working --runs 4
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from neurobody.analysis.lock import lock_analysis
from neurobody.architectures.paper import PRESETS
from neurobody.experiments.massspring import massspring_circuit
from neurobody.experiments.runs import Stepping


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/massspring_lock"), help="output folder (new)")
    p.add_argument(
        "--presets", default="authors_aspiration,exploring,working", help=f"presets, of {', '.join(PRESETS)}"
    )
    p.add_argument("--mu", default="0.8,0.9,0.94,0.96,0.98,0.99,1.0", help="the increasing ladder of fixed mu")
    p.add_argument("--runs", type=int, default=2, help="runs per wave and mu")
    p.add_argument("--revolutions", type=float, default=60.0, help="length of each held run (CPG periods)")
    p.add_argument("--eager", action="store_true", help="do not compile (slow)")
    p.add_argument("--threads", type=int, default=1)
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    names = [n.strip() for n in args.presets.split(",") if n.strip()]
    if unknown := [n for n in names if n not in PRESETS]:
        raise SystemExit(f"unknown preset(s) {unknown}; choose from {', '.join(PRESETS)}")
    if args.out.exists() and any(args.out.iterdir()):
        raise SystemExit(f"{args.out} exists and is not empty: choose a new --out")
    args.out.mkdir(parents=True, exist_ok=True)
    simulator = Stepping(eager=args.eager, progress=False).options()
    mus = [float(m) for m in args.mu.split(",")]
    out = {}
    for name in names:
        start = time.perf_counter()
        config = PRESETS[name]()
        rows = lock_analysis(
            massspring_circuit, config, mus=mus, runs=args.runs, revolutions=args.revolutions, simulator=simulator
        )
        out[name] = {
            "departures": config.departures(),
            "waves": [r.to_json() for r in rows],
            "wall_s": time.perf_counter() - start,
        }
        for r in rows:
            print(
                f"{name}: wave ({r.wave[0]:+.2f}, {r.wave[1]:+.2f})  P {r.performance:.3f}  mu_c {r.mu_c:g}"
                f"  E/E_d < {r.ratio_c:.3f}  E_d > {r.ed_needed:.3f}  steps per revolution "
                + " ".join(f"{s:.2f}" for s in r.step)
            )
    (args.out / "lock.json").write_text(json.dumps(out, indent=1))
    print(f"wrote {args.out}/lock.json")
    return out


if __name__ == "__main__":
    main()
