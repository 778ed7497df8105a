"""E_d through a mass-spring exploration run (``recipes/massspring_aspiration.py``): what the
chaos scores and how low E_d is at each re-entry into the stable regime.

For the basic systems of a finished exploration (a folder written by
``recipes/massspring_explore.py``), :func:`aspiration_report` gives
(:mod:`neurobody.analysis.aspiration`):

* where the chaos is (the share of its samples near the in-phase point) and its score: the map's
  mean over the phases visited while mu > ``mu_min``, on the run's own map and on every other
  map given (the chaos's phases do not depend on the map, so one run scores any), beside the
  stable waves' score P and ``E_d* = max P / G^-1(mu_c)`` (``mu_c`` from the lock analysis,
  :mod:`neurobody.experiments.lock`): over a long chaotic stretch E_d decays towards the chaos's
  score;
* the stretches outside the stable regime: their durations, E_d at the re-entry, and how many
  re-entries come with E_d below the run's ``E_d*`` (those can end on a wave for good);
* each basic system locked for good: E and E_d at its last entry, and where it ended.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch

from ..analysis.aspiration import chaos_score, unstable_stretches
from ..analysis.lock import g_inverse
from ..architectures.paper import EXPLORING_WAVES
from ..blocks.constants import PERIOD
from ..blocks.performance import landscape
from ..recording import Run
from .exploration import WARMUP_PERIODS

__all__ = ["IN_PHASE_RADIUS", "AspirationSettings", "aspiration_report"]

#: the chaos's samples counted as near the in-phase point (0, 0) lie within this on both axes (rad)
IN_PHASE_RADIUS = 0.8


@dataclass(frozen=True)
class AspirationSettings:
    """What the report scores.

    Attributes:
        maps: other maps to score the chaos on, each ``VARIANCE:CENTERS``: sigma^2 and the
            centres as JSON (with the run's heights).
        mu_min: the samples scored as chaos have mu above this.
        mu_c: the mu at which the waves are left (the lock analysis's).
        waves: the stable waves as JSON ``[[phi12, phi13], ...]``.
    """

    maps: tuple[str, ...] = ()
    mu_min: float = 0.9
    mu_c: float = 0.8
    waves: str = json.dumps(EXPLORING_WAVES)

    def __post_init__(self) -> None:
        if not 0 < self.mu_c < 1 or not math.isfinite(self.mu_min):
            raise ValueError(f"mu_c must lie in (0, 1), got {self.mu_c}")
        self.other_maps()
        self.wave_points()

    def other_maps(self) -> list[tuple[float, torch.Tensor]]:
        """``maps`` as (variance, centres ``[N, 2]``)."""
        found = []
        for text in self.maps:
            variance, sep, centers = text.partition(":")
            if not sep:
                raise ValueError(f"a --map must read VARIANCE:CENTERS_JSON, got {text!r}")
            found.append((float(variance), torch.tensor(json.loads(centers), dtype=torch.float64)))
        return found

    def wave_points(self) -> torch.Tensor:
        """``waves`` as ``[W, 2]``."""
        return torch.tensor(json.loads(self.waves), dtype=torch.float64).reshape(-1, 2)


def _quantiles(values: list[float], digits: int) -> str:
    """The 10/50/90% quantiles of ``values``, ``digits`` decimals each."""
    q = torch.quantile(torch.tensor(values, dtype=torch.float64), torch.tensor([0.1, 0.5, 0.9], dtype=torch.float64))
    return "/".join(f"{x:.{digits}f}" for x in q.tolist())


def aspiration_report(folder: Path, settings: AspirationSettings, report: Callable[[str], None] | None = None) -> dict:
    """The numbers of the exploration in ``folder`` (returned as a dict; ``report`` gets them as
    lines). A map whose centres are not one per height of the run's map is refused
    (``ValueError``)."""
    s, say = settings, report or (lambda _: None)
    summary = json.loads((folder / "summary.json").read_text())
    config = summary["config"]
    rec = Run.load(folder / "run").records
    time = rec["time"][0].clone()
    keep = time >= WARMUP_PERIODS * PERIOD
    basic = [b for b, sy in enumerate(summary["systems"]) if sy["kind"] == "basic"]
    mu = rec["controller", "mu"][basic, :, 0].clone()[:, keep]
    e_d = rec["controller", "E_d"][basic, :, 0].clone()[:, keep]
    e = rec["performance", "E"][basic, :, 0].clone()[:, keep]
    phi = rec["phase", "phi"][basic].clone()[:, keep]
    time = time[keep]
    heights = torch.tensor(config["heights"], dtype=torch.float64)
    ratio_c = float(g_inverse(s.mu_c))
    out = {"run": str(folder), "maps": []}
    maps = [("the run's map", float(config["variance"]), torch.tensor(config["centers"], dtype=torch.float64))]
    maps += [(f"--map {v:g}", v, c) for v, c in s.other_maps()]
    if bad := [label for label, _, c in maps if c.shape != (len(heights), 2)]:
        raise ValueError(
            f"{bad}: a map needs {len(heights)} centres [[phi12, phi13], ...], one per height of the run's map"
        )
    chaotic = phi[mu > s.mu_min]
    near = float((chaotic.abs() < IN_PHASE_RADIUS).all(dim=-1).double().mean()) if len(chaotic) else math.nan
    out["near_in_phase"] = near
    say(
        f"{folder}: basic systems {len(basic)}, G^-1({s.mu_c:g}) = {ratio_c:.3f};"
        f" {near:.2f} of the chaos's samples within {IN_PHASE_RADIUS:g} rad of the in-phase point on both axes"
    )
    wave_points = s.wave_points()
    for label, variance, centers in maps:
        score, n = chaos_score(phi, mu, centers, heights, variance, s.mu_min)
        waves = landscape(wave_points, centers, heights, variance)
        top = float(waves.max())
        row = {"map": label, "variance": variance, "centers": centers.tolist(), "chaos_score": score, "samples": n}
        row |= {"wave_scores": waves.tolist(), "ratio": score / top, "ed_needed": top / ratio_c}
        out["maps"].append(row)
        say(
            f"  {label} (sigma^2 {variance:g}): chaos (mu > {s.mu_min:g}, {n} samples) scores {score:.3f};"
            f" waves {'/'.join(f'{p:.3f}' for p in waves.tolist())}; chaos / wave {score / top:.2f}"
            f" (leaving needs > {1 / ratio_c:.2f}); E_d* {top / ratio_c:.3f}"
        )
    ed_needed = out["maps"][0]["ed_needed"]
    stretches = [st for b in range(len(basic)) for st in unstable_stretches(time, mu[b], e_d[b], e[b])]
    if stretches:
        low = sum(st.ed_entry < ed_needed for st in stretches)
        out["stretches"] = {"count": len(stretches), "reentries_below_ed_needed": low}
        say(
            f"  {len(stretches)} stretches outside the stable regime: duration (10/50/90%) "
            f"{_quantiles([st.duration for st in stretches], 0)} s, max {max(st.duration for st in stretches):.0f} s;"
            f" E_d at the exit {_quantiles([st.ed_exit for st in stretches], 3)}, at the re-entry"
            f" {_quantiles([st.ed_entry for st in stretches], 3)}; mean E"
            f" {_quantiles([st.mean_e for st in stretches], 3)}; {low} re-entries with E_d < {ed_needed:.3f}"
        )
    out["locked"] = []
    for k, b in enumerate(basic):
        sy = summary["systems"][b]
        if not sy["stopped_for_good"]:
            continue
        i = min(int((time < sy["last_entry_s"]).sum()), len(time) - 1)
        lock = {"seed": sy["seed"], "entry_s": sy["last_entry_s"], "E": float(e[k, i]), "E_d": float(e_d[k, i])}
        lock["final_phi"] = phi[k, -1].tolist()
        out["locked"].append(lock)
        say(
            f"  basic seed {sy['seed']} locked at {sy['last_entry_s']:.0f} s: E {lock['E']:.3f}, E_d {lock['E_d']:.3f};"
            f" ends at ({lock['final_phi'][0]:+.2f}, {lock['final_phi'][1]:+.2f})"
        )
    return out
