"""Exploration of the simple quadruped with and without reflex learning (Shim & Husbands 2015,
section 4.6, Figure 16).

The quadruped (:mod:`bodies.quadruped`): a spherical torso, four legs, a horizontal and a
vertical hip joint per leg, each driven by an antagonistic muscle pair (16 CPG-muscle units), on
a flat floor; its Ib signal is the muscle tension. Limb phases (Figure 11's analysis) are those of
each leg's horizontal-hip flexor CPG (CPGs 1, 3, 5 and 7: front left, front right, back left,
back right), so there are three limb phase differences.

Time scale: tau = 0.2 s (T = 1.62 s), as for the swimmer, so that the two robots share one
neural parameter set as in the paper (section 4.6: "Parameter values were the same as in the
swimming robot example"). The authors' later walker code used tau = 0.4; here the hand-set trot
covers about 0.18 m per stride at tau = 0.2 against 0.12 m at 0.4, and the exploration needs
half the simulated time. Every other neural parameter is the mass-spring's.

E scale: the hand-set gait is a trot (diagonal legs in phase, each leg's lift a quarter period
ahead of its forward swing, as the trot of ``tests/bodies/test_mujoco_bodies.py``); speed_scale = 1 /
its speed, so it scores E = 1 (about 0.11 m/s at tau = 0.2).

    python recipes/quadruped_explore.py --out runs/quad_small          # small default, a few minutes
    python recipes/quadruped_explore.py --out runs/quad_full --seeds 32 --duration 2000
    python recipes/quadruped_explore.py --analyse runs/quad_full   # its statistics again (statistics.json)
    python recipes/quadruped_explore.py --resume runs/quad_full    # a killed study goes on where it stopped

See ``--help`` for the options and outputs (:mod:`neurobody.experiments.robots`).
"""

from __future__ import annotations

from collections.abc import Sequence

from neurobody.experiments.robot_registry import load_robot
from neurobody.experiments.robots import robot_main


def main(argv: Sequence[str] | None = None) -> dict:
    return robot_main(load_robot("quadruped"), argv, __doc__)


if __name__ == "__main__":
    main()
