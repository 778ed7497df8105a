"""Calibrate the mass-spring model's open parameters to the paper's basic-system figures (CMA-ES).

The paper gives several parameters only as "chosen after preliminary experiments" and one of
its models does not work as printed. This recipe fits the chosen parameters (each within bounds;
the printed value, where there is one, is the start and a fitted value away from it a
departure) to what the paper publishes about the basic system
(:mod:`neurobody.experiments.calibrate`). Every generation is one compiled batch: each
candidate's grid, in-phase run and fixed-mu runs, with its parameters per batch element. With
Ray installed (the ray extra) the generation's candidates are split into Ray tasks, one batch
each (``--workers``, ``--ray-cpus``, ``--ray-address``), which gives each candidate the terms it
gets in one batch.

Writes ``calibration.json`` (the parameters found, each objective term, the departures, the
history and each term's sensitivity to each parameter), ``summary.json`` and
``calibration_history.png`` to ``--out``.

    python recipes/massspring_calibrate.py                          # 8 parameters, 12 generations
    python recipes/massspring_calibrate.py --params eps_coupling,delta --generations 20
"""

from __future__ import annotations

import json
from dataclasses import asdict, replace

import torch

from neurobody.experiments import cli
from neurobody.experiments.calibrate import CalibrationSettings, calibration_study
from neurobody.experiments.runs import new_out_folder


def main(argv: list[str] | None = None) -> dict:
    p = cli.recipe_parser(__doc__, "runs/massspring_calibrate")
    cli.add_settings_arguments(p, CalibrationSettings)
    cli.add_stepping_arguments(p)
    cli.add_worker_arguments(p)
    args = cli.parse(p, argv)
    try:
        settings, workers = cli.settings_from(args, CalibrationSettings), cli.workers_of(args)
    except ValueError as err:
        p.error(str(err))
    torch.set_num_threads(args.threads)
    new_out_folder(args.out)
    stepping = replace(cli.stepping_of(args), progress=False)  # a batch per generation: no progress bars
    study = calibration_study(settings, stepping.options(), workers, args.out, print)
    result = study.result
    # the command line, as the summary has always kept it
    options = {"out": str(args.out)} | asdict(settings) | {"params": ",".join(settings.params)}
    options |= {"stepping": stepping.mode, "threads": args.threads, "workers": args.workers}
    options |= {"ray_address": args.ray_address, "ray_cpus": args.ray_cpus}
    summary = study.summary(options)
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))
    print("parameters:", json.dumps(result.parameters))
    print("terms:", json.dumps({k: round(v, 4) for k, v in result.terms.items()}))
    print("start terms:", json.dumps({k: round(v, 4) for k, v in study.start_terms.items()}))
    print("departures from the printed values:", json.dumps(result.departures))
    print(f"wrote {args.out}/calibration.json, summary.json, calibration_history.png")
    return summary


if __name__ == "__main__":
    main()
