"""An evolutionary baseline on the simple quadruped: CMA-ES tunes the CPGs'
phase offsets with the sensory loop cut (``--mode open_loop``: 7 pair phases against the front
left leg's horizontal hip, each pair's extensor in antiphase) or the initial phases and each
pair's Ia and II reflex weights with the full architecture running (``--mode closed_loop``: 7 + 16
numbers).

    python recipes/quadruped_evolve.py --out runs/quad_evolve --budget 1000      # both searches
    python recipes/quadruped_evolve.py --out runs/quad_evolve2 --exploration runs/quad_full
    python recipes/quadruped_evolve.py --resume runs/quad_evolve   # a killed study goes on where it stopped

See ``--help`` for how the comparison is made and what it writes
(:mod:`neurobody.experiments.evolution`).
"""

from __future__ import annotations

from collections.abc import Sequence

from neurobody.experiments.evolution import evolution_main
from neurobody.experiments.robot_registry import load_robot


def main(argv: Sequence[str] | None = None) -> dict:
    return evolution_main(load_robot("quadruped"), argv, __doc__)


if __name__ == "__main__":
    main()
