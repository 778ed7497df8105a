"""Exploration of the three-fin swimmer with and without reflex learning (Shim & Husbands 2015,
section 4.5.1, Figures 11-15).

The swimmer (:mod:`bodies.swimmer`): three arms on muscle-driven hinges, passive compliant fins,
MuJoCo's fluid; six CPG-muscle units; each arm's Ib signal is its fin's bending angle, fed with
opposite signs to the arm's two CPGs. Limb phases (Figure 11) are those of each arm's flexor CPG
(CPGs 1, 3 and 5).

Time scale: tau = 0.2 s (T = 1.62 s, about 0.6 strokes per second) instead of the paper's tau =
1 (T = 8.1 s). The hand-set gait swims about 0.06 m per stroke whether tau is 0.2 or 0.4 (the
distance per stroke barely depends on the stroke rate here), so tau = 0.2 halves the simulated
time an exploration needs. Every other neural parameter is the mass-spring's.

E scale: the hand-set gait is the coordinated pattern of ``shared/BODIES.md``, arm phases
(0, pi, pi), each arm's flexor and extensor in antiphase; speed_scale = 1 / its speed, so it
scores E = 1 (about 0.037 m/s at tau = 0.2).

    python recipes/swimmer_explore.py --out runs/swim_small            # small default, a few minutes
    python recipes/swimmer_explore.py --out runs/swim_full --seeds 32 --duration 2000
    python recipes/swimmer_explore.py --out runs/swim_f1 --seeds 32 --duration 2000 --stroke-filter 1
    python recipes/swimmer_explore.py --analyse runs/swim_full   # its statistics again (statistics.json)
    python recipes/swimmer_explore.py --resume runs/swim_full    # a killed study goes on where it stopped

See ``--help`` for the options and outputs (:mod:`neurobody.experiments.robots`).
"""

from __future__ import annotations

from collections.abc import Sequence

from neurobody.experiments.robot_registry import load_robot
from neurobody.experiments.robots import robot_main


def main(argv: Sequence[str] | None = None) -> dict:
    return robot_main(load_robot("swimmer"), argv, __doc__)


if __name__ == "__main__":
    main()
