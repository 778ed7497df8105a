"""What every experiment shares: the stepping options, new output folders, the reuse of complete
runs on resume, the continuation of a batch's run where a killed task left it, and the command
line a study was started with, so that ``--resume RUN`` goes on with it."""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from tensordict import TensorDict

from ..recording import Run, RunFolderError
from ..simulator import Simulator
from ..stepping import Mode, mode_of
from ..versioning import RunMismatchError

__all__ = [
    "DEFAULT_STEPPING",
    "LOOP_CHUNK",
    "UNROLLED_CHUNK",
    "Stepping",
    "new_out_folder",
    "new_study",
    "parse_resumable",
    "reusable",
    "run_batch",
]

#: steps per call: a looped chunk compiles one step whatever its length (a fused one takes its
#: samples inside the call: 50 at the paper scale's every 100 steps); an unrolled one compiles
#: every step of it (minutes at 4 steps)
LOOP_CHUNK, UNROLLED_CHUNK = 5000, 2


@dataclass(frozen=True)
class Stepping:
    """How an experiment steps its circuits (:class:`~neurobody.simulator.Simulator` options).

    Attributes:
        mode: the stepping mode (:mod:`neurobody.stepping`; default ``"fused"``, the circuit's
            step as one C++ loop over systems and steps, compiled in seconds).
        chunk: steps per call (default :data:`LOOP_CHUNK`; :data:`UNROLLED_CHUNK` for
            ``"unrolled"``, whose compiled graph grows with the chunk).
        progress: show progress bars.
    """

    mode: str = Mode.FUSED.value
    chunk: int | None = None
    progress: bool = True

    def __post_init__(self) -> None:
        mode_of(self.mode)
        if self.chunk is not None and self.chunk < 1:
            raise ValueError(f"Stepping.chunk must be >= 1, got {self.chunk}")

    def options(self) -> dict[str, Any]:
        """The simulator keywords."""
        mode = mode_of(self.mode)
        return {
            "stepping": mode,
            "chunk": self.chunk or (UNROLLED_CHUNK if mode is Mode.UNROLLED else LOOP_CHUNK),
            "progress": self.progress,
        }


#: fused stepping with progress bars, the experiments' default
DEFAULT_STEPPING = Stepping()


def new_out_folder(out: Path, resume: bool = False, hint: str = "") -> None:
    """Create an experiment's output folder; one that already holds files is refused
    (``SystemExit``, with ``hint`` added to the message) unless ``resume``."""
    if out.exists() and any(out.iterdir()) and not resume:
        raise SystemExit(f"{out} exists and is not empty: choose a new --out{hint}")
    out.mkdir(parents=True, exist_ok=True)


def run_batch(sim: Simulator, state: TensorDict, duration: float, folder: Path, label: str) -> tuple[Run, str]:
    """A batch's run of ``duration`` s labelled ``label`` (saved in its meta) in ``folder``, and
    how it was got: ``"reused"`` (a complete run of that label and duration was there),
    ``"resumed"`` (an incomplete one was, left by a task killed part way: a dead worker, a lost
    node, a killed driver; :meth:`~neurobody.simulator.Simulator.resume` finishes it) or
    ``"ran"`` (anything else there is removed and the run made anew). So a task run again loses
    none of the work its first attempt saved."""
    saved = _saved(folder, duration, label)
    if saved is not None:
        if saved.complete:
            return saved, "reused"
        try:
            return sim.resume(folder), "resumed"
        except RunMismatchError:
            pass  # made by another configuration (e.g. stepping): run anew
    if folder.exists():
        shutil.rmtree(folder)
    return sim.run(state, duration, out_dir=folder, meta={"label": label}), "ran"


def reusable(folder: Path, duration: float, label: str) -> Run | None:
    """The complete run of ``duration`` s labelled ``label`` in ``folder``, else ``None``."""
    saved = _saved(folder, duration, label)
    return saved if saved is not None and saved.complete else None


def _saved(folder: Path, duration: float, label: str) -> Run | None:
    """The run in ``folder`` if it loads and is one of ``duration`` s labelled ``label``."""
    if not (folder / "meta.json").exists():
        return None
    try:
        saved = Run.load(folder)
    except (RunFolderError, RunMismatchError):
        return None
    return saved if saved.meta.get("label") == label and saved.meta.get("duration") == duration else None


#: the file in a study's output folder that keeps the command line it was started with
ARGUMENTS = "arguments.json"


def parse_resumable(p: argparse.ArgumentParser, argv: Sequence[str] | None) -> tuple[argparse.Namespace, bool]:
    """Parse ``argv`` with ``p`` (which has an ``--out``), adding ``--resume RUN``: a study started
    with ``--out RUN`` goes on with the options it was started with (saved in ``RUN`` by
    :func:`new_study`). Returns the options and whether they resume."""
    p.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="RUN",
        help="go on with the interrupted study in RUN, with the options it was started with (give no other)",
    )
    argv = list(sys.argv[1:] if argv is None else argv)
    args = p.parse_args(argv)
    if args.resume is None:
        args.argv = argv
        return args, False
    if len(argv) != 2:
        p.error("--resume RUN takes no other option: the study goes on with those it was started with")
    saved = args.resume / ARGUMENTS
    if not saved.is_file():
        p.error(
            f"{args.resume} holds no {ARGUMENTS}: it is not a study this recipe started, or one from before --resume"
        )
    argv = json.loads(saved.read_text()) + ["--out", str(args.resume)]
    args = p.parse_args(argv)
    args.argv = argv
    return args, True


def new_study(out: Path, args: argparse.Namespace, resume: bool) -> None:
    """The output folder of a study parsed by :func:`parse_resumable`: a new one (refused where it
    holds files) that keeps the command line, or on resume the study's own."""
    new_out_folder(out, resume, hint=" (or --resume it)")
    if not resume:
        # the output folder is where the study is found again, not an option to keep
        options, given = [], iter(args.argv)
        for a in given:
            if a == "--out":
                next(given, None)
            elif not a.startswith("--out="):
                options.append(a)
        (out / ARGUMENTS).write_text(json.dumps(options))
