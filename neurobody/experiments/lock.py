"""The lock analysis of the mass-spring configurations: can the exploration ever leave a stable
wave? For each preset, the two stable rotating waves, their performance on the configuration's
map, the smallest mu at which each is left and the E_d a system sitting on it needs to leave it
(:mod:`neurobody.analysis.lock`; ``recipes/massspring_lock.py``)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ..analysis.lock import lock_analysis
from ..architectures.paper import PRESETS
from .massspring import massspring_circuit

__all__ = ["LockSettings", "lock_study"]


@dataclass(frozen=True)
class LockSettings:
    """What the lock analysis runs.

    Attributes:
        presets: the configurations, names of :data:`~neurobody.architectures.paper.PRESETS`.
        mu: the increasing ladder of fixed mu.
        runs: runs per wave and mu.
        revolutions: length of each held run (CPG periods).
    """

    presets: tuple[str, ...] = ("authors_aspiration", "exploring", "working")
    mu: tuple[float, ...] = (0.8, 0.9, 0.94, 0.96, 0.98, 0.99, 1.0)
    runs: int = 2
    revolutions: float = 60.0

    def __post_init__(self) -> None:
        if unknown := [n for n in self.presets if n not in PRESETS]:
            raise ValueError(f"unknown preset(s) {unknown}; choose from {', '.join(PRESETS)}")


def lock_study(
    settings: LockSettings, out: Path, simulator: dict[str, Any], report: Callable[[str], None] | None = None
) -> dict:
    """The lock analysis of each of ``settings.presets`` with the ``simulator`` options, written
    to ``out / "lock.json"`` and returned; ``report`` gets a line per wave."""
    found = {}
    for name in settings.presets:
        start = time.perf_counter()
        config = PRESETS[name]()
        rows = lock_analysis(
            massspring_circuit,
            config,
            mus=list(settings.mu),
            runs=settings.runs,
            revolutions=settings.revolutions,
            simulator=simulator,
        )
        found[name] = {
            "departures": config.departures(),
            "waves": [r.to_json() for r in rows],
            "wall_s": time.perf_counter() - start,
        }
        for r in rows if report is not None else []:
            steps = " ".join(f"{v:.2f}" for v in r.step)
            report(
                f"{name}: wave ({r.wave[0]:+.2f}, {r.wave[1]:+.2f})  P {r.performance:.3f}  mu_c {r.mu_c:g}"
                f"  E/E_d < {r.ratio_c:.3f}  E_d > {r.ed_needed:.3f}  steps per revolution {steps}"
            )
    (out / "lock.json").write_text(json.dumps(found, indent=1))
    return found
