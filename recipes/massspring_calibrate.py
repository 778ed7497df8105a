"""Calibrate the mass-spring model's open parameters to the paper's basic-system figures (CMA-ES).

The paper gives several parameters only as "chosen after preliminary experiments" and one of
its models does not work as printed. This recipe fits the chosen parameters (each within bounds;
the printed value, where there is one, is the start and a fitted value away from it a
departure) to what the paper publishes about the basic system
(:mod:`neurobody.analysis.paper_fit`): Figure 4's attractors and unstable in-phase point,
Figure 5's least stable region A, Figure 3's waves stable at mu = 0.9, weakly chaotic near 0.96
and chaotic at 1. Every generation is one compiled batch: each candidate's grid, in-phase run
and fixed-mu runs, with its parameters per batch element. With Ray installed (the ray extra) the
generation's candidates are split into Ray tasks, one batch each (``--workers``, ``--ray-cpus``,
``--ray-address``; :func:`neurobody.experiments.parallel.split_evaluate`), which gives each
candidate the terms it gets in one batch.

Writes ``calibration.json`` (the parameters found, each objective term, the departures, the
history and each term's sensitivity to each parameter) and ``calibration_history.png`` to
``--out``.

    python recipes/massspring_calibrate.py                          # 8 parameters, 12 generations
    python recipes/massspring_calibrate.py --params eps_coupling,delta --generations 20
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402

from neurobody.analysis.paper_fit import DEFAULT_WEIGHTS, paper_objective  # noqa: E402
from neurobody.architectures import PaperConfig  # noqa: E402
from neurobody.calibration import FreeParameter, calibrate  # noqa: E402
from neurobody.experiments.massspring import massspring_circuit
from neurobody.experiments.parallel import BACKENDS, Workers, ray_session, split_evaluate  # noqa: E402
from neurobody.experiments.runs import Stepping  # noqa: E402

#: What may be fitted: bounds, the printed value (None: the paper prints none that works) and the start.
SPACE = {
    "eps_coupling": FreeParameter("eps_coupling", 0.011, 0.2, printed=0.022),
    "delta": FreeParameter("delta", 0.004, 0.06, printed=0.013),
    "prestretch": FreeParameter("prestretch", 1.5, 3.0, printed=None, start=2.0),
    "g": FreeParameter("g", 0.03, 0.4, printed=0.1),
    "damping": FreeParameter("damping", 0.5, 4.0, printed=2.0),
    "mass": FreeParameter("mass", 0.5, 2.0, printed=1.0),
    "ib_sign": FreeParameter("ib_sign", -2.0, -0.2, printed=None, start=-1.0),
    "spindle_weight": FreeParameter("spindle_weight", 0.1, 1.5, printed=0.6),
}


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/massspring_calibrate"), help="output folder (new)")
    p.add_argument("--params", default=",".join(SPACE), help=f"parameters to fit, of {', '.join(SPACE)}")
    p.add_argument("--generations", type=int, default=12)
    p.add_argument("--population", type=int, help="candidates per generation (default CMA-ES's 4 + 3 ln n)")
    p.add_argument("--sigma", type=float, default=0.25, help="initial step, a fraction of each range")
    p.add_argument("--grid", type=int, default=4, help="Figure 4's grid per axis, per candidate")
    p.add_argument("--fig3-runs", type=int, default=2, help="runs per mu of Figure 3, per candidate")
    p.add_argument("--revolutions", type=float, default=100.0, help="length of every run, CPG periods")
    p.add_argument("--dt", type=float, default=0.01)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eager", action="store_true", help="do not compile (slow)")
    p.add_argument("--threads", type=int, default=1)
    p.add_argument(
        "--workers",
        choices=BACKENDS,
        default="auto",
        help="auto: each generation's candidates split into Ray tasks when Ray is installed, else one batch",
    )
    p.add_argument("--ray-address", help="a running Ray cluster's address (default: a local Ray on this machine)")
    p.add_argument("--ray-cpus", type=int, help="CPUs of the local Ray (default: all); also the tasks per generation")
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    names = [n.strip() for n in args.params.split(",") if n.strip()]
    unknown = [n for n in names if n not in SPACE]
    if unknown:
        raise SystemExit(f"unknown parameter(s) {unknown}; choose from {', '.join(SPACE)}")
    if args.out.exists() and any(args.out.iterdir()):
        raise SystemExit(f"{args.out} exists and is not empty: choose a new --out")
    args.out.mkdir(parents=True, exist_ok=True)
    simulator = Stepping(eager=args.eager, progress=False).options()
    evaluate = paper_objective(
        massspring_circuit,
        PaperConfig(dt=args.dt),
        names,
        grid=args.grid,
        fig3_runs=args.fig3_runs,
        revolutions=args.revolutions,
        seed=args.seed,
        simulator=simulator,
    )
    start = time.perf_counter()

    def progress(g: int, best: float) -> None:
        print(f"generation {g + 1}/{args.generations}: best objective {best:.4f} ({time.perf_counter() - start:.0f} s)")

    params = [SPACE[n] for n in names]
    workers = Workers(args.workers, args.ray_address, args.ray_cpus, args.threads)
    if workers.uses_ray:
        evaluate = split_evaluate(evaluate, workers)
    with ray_session(workers):
        result = calibrate(
            evaluate,
            params,
            DEFAULT_WEIGHTS,
            generations=args.generations,
            population=args.population,
            sigma=args.sigma,
            seed=args.seed,
            progress=progress,
        )
        # the working configuration's terms, for comparison (one more batch)
        start_terms = {k: float(v[0]) for k, v in evaluate(torch.tensor([[p.initial for p in params]])).items()}
    result.save(args.out / "calibration.json")
    summary = {
        "parameters": result.parameters,
        "terms": result.terms,
        "objective": result.objective,
        "start_terms": start_terms,
        "departures": result.departures,
        "settings": {k: str(v) if isinstance(v, Path) else v for k, v in vars(args).items()},
        "wall_s": time.perf_counter() - start,
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot([h["best"] for h in result.history], label="best")
    ax.plot([h["mean"] for h in result.history], label="generation mean")
    ax.set(xlabel="generation", ylabel="objective", title=f"Calibration of {', '.join(names)}")
    ax.legend()
    fig.tight_layout()
    fig.savefig(args.out / "calibration_history.png", dpi=120)
    plt.close(fig)
    print("parameters:", json.dumps(result.parameters))
    print("terms:", json.dumps({k: round(v, 4) for k, v in result.terms.items()}))
    print("start terms:", json.dumps({k: round(v, 4) for k, v in start_terms.items()}))
    print("departures from the printed values:", json.dumps(result.departures))
    print(f"wrote {args.out}/calibration.json, summary.json, calibration_history.png")
    return summary


if __name__ == "__main__":
    main()
