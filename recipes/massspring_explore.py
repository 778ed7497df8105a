"""Chaotic exploration of the mass-spring system, without and with reflex learning (sections 4.3-4.4,
Figures 6-9).

The basic system (homosynaptic unit reflex weights, learning off) and the system with reflex
learning (eqs 11-12) explore the paper's performance landscape (eqs 20-23: four Gaussians of
variance 0.4 with peaks A 1.0, B 0.8, C 0.6, D 0.4 at Figure 5's positions) through the
performance-driven bifurcation of eqs (8)-(10). ``--seeds`` systems of each kind start from
random phases (a seeded generator; seed ``i`` of both kinds starts from the same phases) and all
are stepped together as one batch (``PaperConfig.learning`` a 0/1 tensor per system); the study is
:func:`neurobody.experiments.exploration.exploration_study`.

A *visit* is a stretch of the stable regime (mu < 0.001), assigned to the quadrant A-D holding
most of its samples (:mod:`neurobody.analysis.visits`). The first two periods (before the first
phase measurement) are left out of the statistics.

Writes to ``--out``:

* ``fig6_epochs.png``: mu, E and E_d, z and the phases around a few visits of one system;
* ``fig7_basic_points.png``, ``fig7_learning_points.png``: the points visited in the stable
  regime, coloured by region; ``fig7_region_bars.png`` (visit duration and count per region),
  ``fig7_performance_histograms.png`` (visits per bin of their highest performance);
* ``fig9_{basic,learning}_points.png`` (visited points coloured by performance),
  ``fig9_{basic,learning}_maxima.png`` (the highest point of each visit) and
  ``fig9_{basic,learning}_zoom.png`` (the 3rd quadrant, region A, magnified);
* ``fig8_landscapes.png`` (unless ``--no-figure8``): the landscape deformation of section 4.4,
  one row per sequence (A: learning again and again for region A's centre, held by hand;
  B: learning for the pattern the system entrained to on the previous landscape), the basic
  landscape S first (:mod:`neurobody.analysis.landscape_learning`);
* ``run/`` (the streamed TensorDict logs, events and final state), ``visits.csv`` and
  ``summary.json``: per system kind and seed, visit counts and durations per region, residence,
  max E, the fraction of time in A, max |w|, whether exploration stopped for good (no exit after
  a last entry into the stable regime at least 100 periods, or a tenth of the run, before its
  end), whether the mechanism works at all (no basic system locked, all four regions visited, mu
  above 0.95 in every system, learning longer in A), the claims (d)-(f) of the reproduction with
  their numbers, wall times and system-steps per second;
* ``logs/exploration/``: E, mu, E_d and the visits of every system as scalars of a TorchRL logger
  (``--logger``: CSV files by default, TensorBoard or Weights & Biases when installed).

    python recipes/massspring_explore.py                      # the main job: 16 + 16 x 10^4 periods, minutes
    python recipes/massspring_explore.py --seeds 16 --periods 10000 --every 100 --no-figure8
    python recipes/massspring_explore.py --paper-scale --no-figure8   # 16 + 16 x 1.25e5 periods
    python recipes/massspring_explore.py --analyse runs/massspring_explore   # judge a finished study again
"""

from __future__ import annotations

from neurobody.experiments.exploration.command import exploration_main


def main(argv: list[str] | None = None) -> dict:
    return exploration_main(argv, __doc__)


if __name__ == "__main__":
    main()
