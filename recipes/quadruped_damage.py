"""Re-adaptation after damage on the simple quadruped (beyond the paper; the 2015 paper's future
work): the system discovers a gait, then one leg is damaged at ``--damage-time`` during the same
run (the muscles of both its hip joints keep ``--factor`` of their strength; 0: the leg is
paralysed and hangs passive), its performance drops, the exploration resumes and finds a new gait.

The damage scales each muscle's whole force (eq 15) and its tension signal (eq 4) at once
(:class:`bodies.mujoco.MuscleDamage`). Recovery, performance regained and the change of
gait (limb phases) per system: see :mod:`neurobody.experiments.damage`.

    python recipes/quadruped_damage.py --out runs/qd_small --seeds 4 --duration 300 --damage-time 120 --baseline 60
    python recipes/quadruped_damage.py --out runs/quad_damage --seeds 16 --duration 1500 --damage-time 600
    python recipes/quadruped_damage.py --resume runs/quad_damage   # a killed study goes on where it stopped

Outputs: damage_time_courses.png (E and mu across the damage), damage_limb_phases.png (the
limb phases before and after), before_after_damage.mp4, summary.json, exploration/records.
"""

from __future__ import annotations

from collections.abc import Sequence

from bodies.quadruped import LEGS
from neurobody.experiments.damage import damage_main
from neurobody.experiments.robot_registry import load_robot

#: Each leg's joints: the horizontal (fore-aft) and the vertical (lift) hip.
LEG_JOINTS = {leg: (f"hip_h_{leg}", f"hip_v_{leg}") for leg in LEGS}


def main(argv: Sequence[str] | None = None) -> dict:
    return damage_main(load_robot("quadruped"), LEG_JOINTS, argv, __doc__)


if __name__ == "__main__":
    main()
