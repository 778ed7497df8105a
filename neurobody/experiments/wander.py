"""How far the mass-spring's phases wander at fixed mu, over a grid of parameters, in one batch
(``recipes/massspring_wander.py``).

Figure 3 asks whether the rotating waves hold at a given mu and whether the chaos near mu = 1
"briskly wanders around phase space" (one merged chaotic attractor) or stays next to the waves.
Every combination of the axes' values (PaperConfig fields, ``fixed_mu`` among them) runs
``runs`` times from random phases, learning off, all in one batch; over the second half of each
run :func:`wander_study` measures the phase change per revolution (rad) and the share of the
10 x 10 cells of the torus its Poincare points visit (a point per revolution,
:func:`~neurobody.analysis.phase_wander`).
"""

from __future__ import annotations

import itertools
import json
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch

from ..analysis import phase_wander, random_phases
from ..analysis.plotting_massspring import plot_wander
from ..architectures.paper import PRESETS, with_settings
from ..blocks.constants import PERIOD
from ..simulator import Simulator
from .exploration import DEFAULT_PRESET
from .massspring import massspring_circuit
from .runs import Stepping

__all__ = ["WanderSettings", "wander_study"]


@dataclass(frozen=True)
class WanderSettings:
    """The wander grid.

    Attributes:
        preset: the configuration, a name of :data:`~neurobody.architectures.paper.PRESETS`.
        settings: PaperConfig fields set on it, each ``FIELD=JSON``.
        axis: the grid's axes, each a numeric PaperConfig field and its values ``FIELD=V1,V2,...``
            (the grid is their product; ``fixed_mu=1`` where fixed_mu is not one of them).
        runs: runs per combination.
        revolutions: run length in CPG periods.
        seed: seed of the random initial phases.
    """

    preset: str = DEFAULT_PRESET
    settings: tuple[str, ...] = ()
    axis: tuple[str, ...] = ()
    runs: int = 2
    revolutions: float = 200.0
    seed: int = 3

    def __post_init__(self) -> None:
        if self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {self.preset!r}")
        if bad := [item for item in self.axis if "=" not in item]:
            raise ValueError(f"an axis must read FIELD=V1,V2,..., got {bad[0]!r}")

    def axes(self) -> dict[str, list[float]]:
        """The axes by field, ``fixed_mu`` among them."""
        axes = {}
        for item in self.axis or ("fixed_mu=1",):
            name, _, values = item.partition("=")
            axes[name] = [float(v) for v in values.split(",")]
        axes.setdefault("fixed_mu", [1.0])
        return axes


def wander_study(
    settings: WanderSettings, out: Path, stepping: Stepping, report: Callable[[str], None] | None = None
) -> dict:
    """The wander of every combination of ``settings``' axes, one batch stepped with ``stepping``:
    writes ``out / "wander.json"`` (returned) and ``out / "wander.png"`` (cells visited against the
    phase change, per run); ``report`` gets a line per combination."""
    s = settings
    axes = s.axes()
    names = list(axes)
    combos = list(itertools.product(*(axes[n] for n in names)))
    rows = [dict(zip(names, c, strict=True)) for c in combos for _ in range(s.runs)]
    per_batch = {n: torch.tensor([r[n] for r in rows], dtype=torch.float64) for n in names}
    config = with_settings(PRESETS[s.preset](), list(s.settings)).with_(learning=0.0, **per_batch)
    circuit = massspring_circuit(config, initial_phase=random_phases(len(rows), s.seed))
    sim = Simulator(circuit, config.dt, every=10**9, **stepping.options())
    duration = s.revolutions * PERIOD
    start = time.perf_counter()
    run = sim.run(circuit.initial_state(len(rows)), duration)
    wall = time.perf_counter() - start
    ev = run.events["phase.phase"]
    step, cells = phase_wander(ev.batch, ev.time, ev.values, len(rows), after=duration / 2)
    results = []
    for i in range(0, len(rows), s.runs):
        r = dict(rows[i])
        r["step_rad_per_revolution"] = step[i : i + s.runs].tolist()
        r["cells_visited_fraction"] = cells[i : i + s.runs].tolist()
        results.append(r)
        if report is not None:
            report(
                " ".join(f"{n}={rows[i][n]:g}" for n in names)
                + "  step "
                + " ".join(f"{v:.2f}" for v in r["step_rad_per_revolution"])
                + "  cells "
                + " ".join(f"{c:.2f}" for c in r["cells_visited_fraction"])
            )
    summary = {
        "preset": s.preset,
        "settings": list(s.settings),
        "departures": config.with_(**{n: rows[0][n] for n in names}).departures(),
        "axes": axes,
        "runs": s.runs,
        "revolutions": s.revolutions,
        "seed": s.seed,
        "wall_s": wall,
        "results": results,
    }
    (out / "wander.json").write_text(json.dumps(summary, indent=1))
    title = f"Wander over the second half of {s.revolutions:g} periods\n{config.departure_note()}"
    plot_wander(step, cells, per_batch["fixed_mu"], title, out / "wander.png")
    return summary
