"""The exploration's verdicts: the mechanism test and claims (d)-(e) of a run, and a finished
study judged again with this version's statistics."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import torch

from ...analysis import (
    Visit,
)
from ...architectures import PaperConfig
from ...recording import Run
from ..claims import claim_d, claim_e, mechanism_test
from ..runs import DEFAULT_STEPPING, Stepping
from .statistics import analyse, confirm_locks


def judge_run(
    config: PaperConfig, run: Run, seeds: int, lock_check: float, stepping: Stepping = DEFAULT_STEPPING
) -> tuple[list[dict], list[list[Visit]], dict[str, torch.Tensor]]:
    """:func:`analyse` of an exploration run of ``config`` (its stable threshold), its final stays
    checked for ``lock_check`` periods by :func:`confirm_locks`."""
    confirmed = confirm_locks(config, run, seeds, lock_check, stepping)
    return analyse(run, seeds, config.eps_stable, confirmed)


def exploration_claims(systems: list[dict]) -> dict[str, dict]:
    """The mechanism test and claims (d) and (e) of :func:`analyse`'s per-system summaries
    (:mod:`neurobody.experiments.claims`)."""
    return {"mechanism": mechanism_test(systems), "d": claim_d(systems), "e": claim_e(systems)}


def rejudge(folder: Path, lock_check: float = 1000.0, stepping: Stepping = DEFAULT_STEPPING) -> dict[str, Any]:
    """The claims of a finished study in ``folder`` (its ``summary.json`` and ``run/``) recomputed
    with this version's statistics: ``{"configuration", "config", "departures", "periods",
    "seeds", "seed", "systems", "claims"}`` (no Figure 8)."""
    folder = Path(folder)
    saved = json.loads((folder / "summary.json").read_text())
    config = PaperConfig.from_summary(saved["config"])
    run = Run.load(folder / "run")
    systems, _, _ = judge_run(config, run, saved["seeds"], lock_check, stepping)
    return {
        "configuration": saved["configuration"],
        "config": config.summary(),
        "departures": config.departures(),
        "unsourced": config.unsourced(),
        "periods": saved["periods"],
        "seeds": saved["seeds"],
        "seed": saved["seed"],
        "systems": systems,
        "claims": exploration_claims(systems),
    }
