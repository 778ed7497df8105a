"""What every experiment shares: the stepping options, new output folders, the reuse of complete
runs on resume."""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..recording import Run

__all__ = ["DEFAULT_STEPPING", "LOOP_CHUNK", "UNROLLED_CHUNK", "Stepping", "complete_run", "new_out_folder"]

#: steps per call: a looped chunk compiles one step whatever its length (a fused one takes its
#: samples inside the call: 50 at the paper scale's every 100 steps); an unrolled one compiles
#: every step of it (minutes at 4 steps)
LOOP_CHUNK, UNROLLED_CHUNK = 5000, 2


@dataclass(frozen=True)
class Stepping:
    """How an experiment steps its circuits (:class:`~neurobody.simulator.Simulator` options).

    Attributes:
        eager: do not compile (slower; no compile wait).
        unrolled: torch.compile unrolled chunks instead of the fused step (the engine's first stepper).
        chunk: steps per call (default :data:`LOOP_CHUNK`, :data:`UNROLLED_CHUNK` unrolled).
        progress: show progress bars.
    """

    eager: bool = False
    unrolled: bool = False
    chunk: int | None = None
    progress: bool = True

    def __post_init__(self) -> None:
        if self.chunk is not None and self.chunk < 1:
            raise ValueError(f"Stepping.chunk must be >= 1, got {self.chunk}")

    def options(self) -> dict[str, Any]:
        """The simulator keywords: by default the fused step (the circuit's step as one C++ loop
        over systems and steps, compiled in seconds; :mod:`neurobody.fused`)."""
        loop = not self.unrolled
        return {
            "compile": False if self.eager else ("fused" if loop else "cpp_wrapper"),
            "loop": loop,
            "chunk": self.chunk or (LOOP_CHUNK if loop else UNROLLED_CHUNK),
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


def complete_run(folder: Path, steps: int, label: str) -> Run | None:
    """The run saved in ``folder`` if it completed all ``steps`` steps and its meta carries
    ``label`` (what it ran, e.g. a sweep batch's configurations), so that a resumed experiment can
    reuse it; else ``None``, and an incomplete or different run there is removed, to be run
    again."""
    meta = folder / "meta.json"
    if meta.exists():
        saved = json.loads(meta.read_text())
        if saved.get("complete") and saved.get("steps") == steps and saved.get("label") == label:
            return Run.load(folder)
    if folder.exists():
        shutil.rmtree(folder)
    return None
