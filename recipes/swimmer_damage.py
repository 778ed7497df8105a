"""Re-adaptation after damage on the three-fin swimmer (beyond the paper; the 2015 paper's future
work): the system discovers a stroke, then one arm is damaged at ``--damage-time`` during the same
run (its muscle pair keeps ``--factor`` of its strength; 0: the arm is paralysed, arm and fin
swing passively in the water, a limp fin), its performance drops, the exploration resumes and
finds a new stroke with the other two arms.

The damage scales each muscle's whole force (eq 15) at once; the arm's Ib signal, the fin's
bending angle (section 4.5.1), still reports the limp fin's motion
(:class:`bodies.mujoco.MuscleDamage`). Recovery, performance regained and the change of gait
(arm phases) per system: see :mod:`neurobody.experiments.damage`.

    python recipes/swimmer_damage.py --out runs/sd_small --seeds 4 --duration 300 --damage-time 120 --baseline 60
    python recipes/swimmer_damage.py --out runs/swim_damage --seeds 16 --duration 1500 --damage-time 600
    python recipes/swimmer_damage.py --resume runs/swim_damage   # a killed study goes on where it stopped

Outputs: damage_time_courses.png (E and mu across the damage), damage_limb_phases.png (the arm
phases before and after), before_after_damage.mp4, summary.json, exploration/records.
"""

from __future__ import annotations

from collections.abc import Sequence

from neurobody.experiments.damage import damage_main
from neurobody.experiments.robot_registry import load_robot

#: Each arm's muscle joint.
ARM_JOINTS = {f"arm_{i}": (f"arm_{i}",) for i in range(3)}


def main(argv: Sequence[str] | None = None) -> dict:
    return damage_main(load_robot("swimmer"), ARM_JOINTS, argv, __doc__)


if __name__ == "__main__":
    main()
