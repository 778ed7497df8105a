"""An evolutionary baseline on the simple quadruped: CMA-ES tunes the CPGs'
phase offsets with the sensory loop cut (``--mode open_loop``: 7 pair phases against the front
left leg's horizontal hip, each pair's extensor in antiphase) or the initial phases and each
pair's Ia and II reflex weights with the full architecture running (``--mode closed_loop``: 7 + 16
numbers), mu held at 0 and no learning, each candidate one batch element for an episode; its
best-so-far E is compared at equal simulated time with the exploration's (basic and learning
systems), with the same speed scale (E = 1: the hand-set trot).

The exploration is loaded from a quadruped exploration's output folder (``--exploration``,
``recipes/quadruped_explore.py``'s) or run first into OUT/exploration (``--exploration-seeds``
systems for ``--exploration-duration`` s, default the CMA-ES budget).

    python recipes/quadruped_evolve.py --out runs/quad_evolve --budget 1000      # both searches
    python recipes/quadruped_evolve.py --out runs/quad_evolve2 --exploration runs/quad_full
    python recipes/quadruped_evolve.py --resume runs/quad_evolve   # a killed study goes on where it stopped

Outputs: evolution.png (best-so-far E against simulated time; the gaits found), summary.json
(:class:`neurobody.experiments.evolution.EvolutionStudy`), and OUT/exploration when run here.
"""

from __future__ import annotations

from collections.abc import Sequence

from neurobody.experiments.evolution import evolution_main
from neurobody.experiments.robot_registry import load_robot


def main(argv: Sequence[str] | None = None) -> dict:
    return evolution_main(load_robot("quadruped"), argv, __doc__)


if __name__ == "__main__":
    main()
