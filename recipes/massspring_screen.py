"""A screen table over finished exploration studies: each study (a folder written by
``massspring_explore.py``) judged again with this version's statistics, one row each: its
departures without a source, the mechanism test's four criteria with their numbers, and the
verdicts of the mechanism, (d) and (e) (:func:`neurobody.experiments.claims.screen_row`).

    python recipes/massspring_screen.py runs/screen/asp_s0 runs/screen/asp_s1 --out screen.md
    python recipes/massspring_screen.py runs/a runs/b --labels "aspiration, seed 0" "aspiration, seed 1"
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from neurobody.experiments import cli
from neurobody.experiments.claims import SCREEN_HEADER, screen_row
from neurobody.experiments.exploration import rejudge


def main(argv: list[str] | None = None) -> str:
    p = cli.recipe_parser(__doc__)
    p.add_argument("studies", type=Path, nargs="+", help="finished studies (summary.json and run/)")
    p.add_argument("--labels", nargs="+", help="a label per study (default: the folder's name)")
    p.add_argument("--lock-check", type=float, default=1000.0, help="periods a final stable stay is stepped on")
    p.add_argument("--out", type=Path, help="also write the table here (Markdown), and each study's claims.json")
    p.add_argument(
        "--reuse", action="store_true", help="take a study's claims.json where one was written after its summary.json"
    )
    cli.add_stepping_arguments(p)
    args = cli.parse(p, argv)
    labels = args.labels or [s.name for s in args.studies]
    if len(labels) != len(args.studies):
        p.error(f"give one label per study: {len(args.studies)} studies, {len(labels)} labels")
    torch.set_num_threads(args.threads)
    rows = [SCREEN_HEADER]
    for label, study in zip(labels, args.studies, strict=True):
        saved = study / "claims.json"
        if args.reuse and saved.exists() and saved.stat().st_mtime >= (study / "summary.json").stat().st_mtime:
            judged = json.loads(saved.read_text())
        else:
            judged = rejudge(study, args.lock_check, cli.stepping_of(args))
        if args.out is not None:
            (study / "claims.json").write_text(json.dumps(judged, indent=1, default=float))
        rows.append(screen_row(label, judged["unsourced"], judged["claims"]))
    table = "\n".join(rows) + "\n"
    if args.out is not None:
        args.out.write_text(table)
    print(table)
    return table


if __name__ == "__main__":
    main()
