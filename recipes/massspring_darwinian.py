"""A Darwinian variant of the learning (beyond the paper; its sections 5-6 call the learning "ultra
elitist": only the last stable visit's reflex weights shape the next search): an archive of the k
best stable visits whose fitness-weighted combination of reflex weights the weights relax towards
while exploring (``archive``), islands of bodies whose archives migrate along a ring every
``--migration-periods`` (``islands``) and the same islands without migration (``isolated``), each
against the paper's single lineage at equal simulated body-time per system (an island of bodies is
one system), on the mass-spring (default) or a robot (``--robot quadruped``, with the CMA-ES
baseline as ``cma_es``).

    python recipes/massspring_darwinian.py --out runs/darwinian_ms --systems 16 --periods 2000
    python recipes/massspring_darwinian.py --out runs/darwinian_quad --robot quadruped --periods 120 \\
        --arms single,archive,islands,cma_es

Outputs: summary.json (neurobody.experiments.darwinian.DarwinianStudy), statistics.md (each arm
against the single lineage: bootstrap intervals over systems, permutation p), best_so_far.png.
"""

from __future__ import annotations

from collections.abc import Sequence

from neurobody.experiments.darwinian import darwinian_main


def main(argv: Sequence[str] | None = None) -> dict:
    return darwinian_main(argv, __doc__)


if __name__ == "__main__":
    main()
