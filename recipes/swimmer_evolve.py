"""An evolutionary baseline on the three-fin swimmer: CMA-ES tunes the CPGs'
phase offsets with the sensory loop cut (``--mode open_loop``: the phases of arms 2 and 3 against
arm 1, each arm's extensor in antiphase) or the initial phases and each arm's Ia and II reflex
weights with the full architecture running (``--mode closed_loop``: 2 + 6 numbers).

    python recipes/swimmer_evolve.py --out runs/swim_evolve --budget 1000       # both searches
    python recipes/swimmer_evolve.py --out runs/swim_evolve2 --exploration runs/swim_full
    python recipes/swimmer_evolve.py --resume runs/swim_evolve   # a killed study goes on where it stopped

See ``--help`` for how the comparison is made and what it writes
(:mod:`neurobody.experiments.evolution`).
"""

from __future__ import annotations

from collections.abc import Sequence

from neurobody.experiments.evolution import evolution_main
from neurobody.experiments.robot_registry import load_robot


def main(argv: Sequence[str] | None = None) -> dict:
    return evolution_main(load_robot("swimmer"), argv, __doc__)


if __name__ == "__main__":
    main()
