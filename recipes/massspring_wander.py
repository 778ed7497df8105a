"""How far the mass-spring's phases wander at fixed mu, over a grid of parameters (one batch).

Figure 3 asks whether the rotating waves hold at a given mu and whether the chaos near mu = 1
"briskly wanders around phase space" (one merged chaotic attractor) or stays next to the waves.
Every combination of the ``--axis`` values (PaperConfig fields, ``fixed_mu`` among them) runs
``--runs`` times from random phases, learning off, all in one batch; over the second half of
each run the recipe measures the phase change per revolution (rad) and the share of the 10 x 10
cells of the torus its Poincare points visit (a point per revolution).

Writes ``wander.json``, ``wander.png`` (cells visited against the phase change, per run) and
prints the table.

    python recipes/massspring_wander.py --axis fixed_mu=0.9,1 --axis g=0.1,0.4,0.6 --axis damping=0.5,2
    python recipes/massspring_wander.py --preset working --axis fixed_mu=1 --axis eps_coupling=0.022,0.044,0.088
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402

from neurobody.analysis import phase_wander, random_phases  # noqa: E402
from neurobody.architectures.paper import PRESETS, with_settings  # noqa: E402
from neurobody.blocks.constants import PERIOD  # noqa: E402
from neurobody.experiments.cli import add_stepping_arguments, stepping_of  # noqa: E402
from neurobody.experiments.exploration import DEFAULT_PRESET  # noqa: E402
from neurobody.experiments.massspring import massspring_circuit  # noqa: E402
from neurobody.experiments.runs import new_out_folder  # noqa: E402
from neurobody.simulator import Simulator  # noqa: E402


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("runs/massspring_wander"), help="output folder (new)")
    p.add_argument("--preset", choices=tuple(PRESETS), default=DEFAULT_PRESET)
    p.add_argument("--set", action="append", default=[], metavar="FIELD=JSON", help="set a PaperConfig field")
    p.add_argument(
        "--axis",
        action="append",
        default=[],
        metavar="FIELD=V1,V2,...",
        help="a numeric PaperConfig field and its values (repeatable; the grid is their product; default fixed_mu=1)",
    )
    p.add_argument("--runs", type=int, default=2, help="runs per combination")
    p.add_argument("--revolutions", type=float, default=200.0, help="run length in CPG periods")
    p.add_argument("--seed", type=int, default=3, help="seed of the random initial phases")
    add_stepping_arguments(p)
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> dict:
    args = parse_args(argv)
    torch.set_num_threads(args.threads)
    new_out_folder(args.out)
    axes = {}
    for item in args.axis or ["fixed_mu=1"]:
        name, sep, values = item.partition("=")
        if not sep:
            raise SystemExit(f"--axis must read FIELD=V1,V2,..., got {item!r}")
        axes[name] = [float(v) for v in values.split(",")]
    axes.setdefault("fixed_mu", [1.0])
    names = list(axes)
    combos = list(itertools.product(*(axes[n] for n in names)))
    rows = [dict(zip(names, c, strict=True)) for c in combos for _ in range(args.runs)]
    per_batch = {n: torch.tensor([r[n] for r in rows], dtype=torch.float64) for n in names}
    config = with_settings(PRESETS[args.preset](), args.set).with_(learning=0.0, **per_batch)
    circuit = massspring_circuit(config, initial_phase=random_phases(len(rows), args.seed))
    sim = Simulator(circuit, config.dt, every=10**9, **stepping_of(args).options())
    duration = args.revolutions * PERIOD
    start = time.perf_counter()
    run = sim.run(circuit.initial_state(len(rows)), duration)
    wall = time.perf_counter() - start
    ev = run.events["phase.phase"]
    step, cells = phase_wander(ev.batch, ev.time, ev.values, len(rows), after=duration / 2)
    results = []
    for i in range(0, len(rows), args.runs):
        r = dict(rows[i])
        r["step_rad_per_revolution"] = step[i : i + args.runs].tolist()
        r["cells_visited_fraction"] = cells[i : i + args.runs].tolist()
        results.append(r)
        print(
            " ".join(f"{n}={rows[i][n]:g}" for n in names),
            " step " + " ".join(f"{s:.2f}" for s in r["step_rad_per_revolution"]),
            " cells " + " ".join(f"{c:.2f}" for c in r["cells_visited_fraction"]),
        )
    summary = {
        "preset": args.preset,
        "settings": args.set,
        "departures": config.with_(**{n: rows[0][n] for n in names}).departures(),
        "axes": axes,
        "runs": args.runs,
        "revolutions": args.revolutions,
        "seed": args.seed,
        "wall_s": wall,
        "results": results,
    }
    (args.out / "wander.json").write_text(json.dumps(summary, indent=1))
    fig, ax = plt.subplots(figsize=(5.5, 4))
    mu = per_batch["fixed_mu"].numpy()
    sc = ax.scatter(torch.nan_to_num(step).numpy(), cells.numpy(), c=mu, cmap="viridis", s=14)
    fig.colorbar(sc, label="μ")
    ax.set(
        xlabel="phase change per revolution (rad)",
        ylabel="share of the torus cells visited",
        title=f"Wander over the second half of {args.revolutions:g} periods\n{config.departure_note()}",
    )
    ax.title.set_fontsize(7)
    fig.tight_layout()
    fig.savefig(args.out / "wander.png", dpi=120)
    plt.close(fig)
    print(f"wrote {args.out}/wander.json, wander.png ({wall:.0f} s)")
    return summary


if __name__ == "__main__":
    main()
