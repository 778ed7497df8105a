"""The architecture of Shim & Husbands (2015), Figure 1, as a circuit builder.

One CPG, SAM, alpha motor neuron and muscle per degree of freedom; the afferents of every muscle
reach every alpha neuron (eq 17, the red connections), each CPG gets its own muscle's Ia, II and
Ib through its SAM (eq 4, the blue connections); a performance measure drives the bifurcation
controller (eqs 8-10), whose z sets every CPG's chaoticity; reflex plasticity (eqs 11-12) learns
the alpha neurons' afferent weights in the stable regime. Everything is built from the public
blocks, so ``docs/tutorial_circuit.md`` composes the same circuit by hand.

The paper is under-specified or fails as printed in places; every reading is a field of
:class:`PaperConfig`, whose defaults are the working configuration, while
:meth:`PaperConfig.printed` gives the model as printed (see ``docs/paper_gaps.md``).
"""

from __future__ import annotations

import functools
import json
import math
import textwrap
from dataclasses import asdict, dataclass, fields, replace

import torch
from torch import Tensor

from ..block import as_parameter
from ..blocks import (
    CPG,
    SAM,
    AlphaMotorNeuron,
    BifurcationController,
    LandscapePerformance,
    MuscleAfferents,
    PhaseMonitor,
    ReflexPlasticity,
    SpeedPerformance,
    VisitArchive,
)
from ..blocks.bifurcation import ASPIRATIONS, z_of_mu
from ..blocks.constants import BVP_DELTA, EPS_COUPLING, EPS_STABLE, PERIOD
from ..blocks.performance import PAPER_CENTERS, PAPER_HEIGHTS
from ..blocks.plasticity import LEARNING_RULES
from ..body import NativeBody
from ..circuit import Circuit

__all__ = [
    "PaperConfig",
    "paper_circuit",
    "paper_wires",
    "EXPLORING_WAVES",
    "EXPLORING_CENTERS",
    "FIRST_EXPLORING_CENTERS",
    "PRESETS",
    "AUTHORS_READINGS",
    "AUTHORS_EPS_STABLE",
    "TEXT_READINGS",
    "with_settings",
]

#: The two stable rotating waves of the mass-spring under :meth:`PaperConfig.exploring`'s body and
#: coupling (:func:`neurobody.analysis.lock.find_waves`: a 4 x 4 grid at mu = 0, 80 periods).
EXPLORING_WAVES = ((1.14, -2.64), (-2.64, 1.14))
#: The map of :meth:`PaperConfig.exploring`: Figure 5's A and D, and B and C moved straight away
#: from their nearest wave of :data:`EXPLORING_WAVES` until each scores 0.01 there with
#: sigma^2 = :data:`EXPLORING_VARIANCE`
#: (``hills_away_from_waves(PAPER_CENTERS, PAPER_HEIGHTS, 0.5, EXPLORING_WAVES, 0.01)``, rounded).
EXPLORING_CENTERS = ((-1.4, -1.3), (-0.76, 2.06), (2.03, -0.82), (1.8, 1.8))
#: the sigma^2 for which :data:`EXPLORING_CENTERS` were placed (Figure 5's caption: 0.4; the
#: exploring preset itself now uses 0.4, which its ablation found better)
EXPLORING_VARIANCE = 0.5
#: eq (10)'s slow-to-fast factor in :meth:`PaperConfig.exploring` (printed: 5)
EXPLORING_ED_RATIO = 25.0
#: The map of :meth:`PaperConfig.first_exploring`: B and C moved until each scores 0.03 at the
#: waves with the caption's sigma^2 = 0.4
#: (``hills_away_from_waves(PAPER_CENTERS, PAPER_HEIGHTS, 0.4, EXPLORING_WAVES, 0.03)``, rounded).
FIRST_EXPLORING_CENTERS = ((-1.4, -1.3), (-1.18, 1.85), (1.82, -1.25), (1.8, 1.8))
#: The bound on each reflex weight row's norm in :meth:`PaperConfig.exploring`.
EXPLORING_WEIGHT_BOUND = 4.0
#: eq (8)'s stable threshold in the authors' later simulator: ``G`` at ``E = 1``, ``E_min = 0``,
#: ``E_d = 1``, i.e. ``1 / (1 + e^8)`` (printed: 0.001)
AUTHORS_EPS_STABLE = 1.0 / (1.0 + math.exp(8.0))

#: The readings taken from the first author's later C++ simulator (revisions of 2014-2022, later
#: than the paper; ``docs/paper_gaps.md``), grouped as :meth:`PaperConfig.authors` stacks them:
#: the aspiration (two levels, G between them, their time constants), the learning rule (LMS with a
#: bias and its error as the motor neuron's feedback) and the phase measurement (at maxima of x).
AUTHORS_READINGS: dict[str, dict[str, object]] = {
    "aspiration": {
        "aspiration": "two_level",
        "ed_tau": 1.0,
        "ed_ratio": 50.0,
        "mu_tau": 0.2,
        "e_tau": 1.0,
        "initial_mu": 0.5,
        "initial_ed": 0.01,
        "eps_stable": AUTHORS_EPS_STABLE,
    },
    "learning": {"learning_rule": "lms", "learning_target": "drive"},
    "phase": {"phase_definition": "maxima"},
}
#: The readings of :meth:`PaperConfig.working`: where the printed text fails or is ambiguous (and
#: the step), each argued in ``docs/paper_gaps.md``.
TEXT_READINGS = ("ib_sign", "amplitude", "ed_rule", "prestretch", "dt")


@dataclass(frozen=True)
class PaperConfig:
    """Every parameter and reading of the paper's neural system (the paper's values by default).

    Readings:
        ib_sign: the sign of S^Ib in the SAM's raw signal (eq 4 prints +1). Default -1: only a
            negative net length feedback gives the paper's landscape (autogenic Ib inhibition).
            A float or ``[B]`` (it is a weight in the SAM).
        phase_offset: the offset of the angle read-out and of the CPGs' initial phases (rad;
            float or ``[B]``).
        prestretch: the body's anchor distance in rest lengths (float or ``[B]``).

    Structural readings (strings, fixed per circuit):
        amplitude: eq (6)'s amplitude, ``"rms"`` (the text: root of the mean square) or
            ``"abs"`` (the printed sqrt((I - Ibar)^2) = |I - Ibar|).
        ed_rule: eq (10), ``"text"`` (E_d falls five times slower than it rises) or
            ``"printed"`` (the printed Heaviside, which does the opposite).
        phase_definition: ``"angle"`` (wrap(atan2(y, x) + phase_offset) of the centred CPG
            state), ``"timing"`` (from interpolated zero-phase crossing times) or ``"maxima"``
            (the authors' simulator: at each oscillator's maximum of x, phases interpolated
            between maxima; :mod:`neurobody.blocks.phase`).
        learning_target: the error of eq (11) relative to ``"alpha"`` (printed) or to the CPG
            ``"drive"`` x^cpg.
        aspiration: eqs (9)-(10), ``"eq10"`` (one aspiration level, as printed) or
            ``"two_level"`` (the authors' later simulator: an upper and a lower level with G
            between them; :mod:`neurobody.blocks.bifurcation`).
        learning_rule: eq (11) as printed (``"eq11"``) or the authors' least-mean-squares rule
            with a bias whose error is the motor neuron's feedback (``"lms"``, with
            ``learning_target="drive"``; :mod:`neurobody.blocks.plasticity`).
        performance: ``"landscape"`` (eqs 20-23, phase-space Gaussians) or ``"speed"``
            (eqs 24-25, the low-passed centre-of-mass speed).

    Numeric parameters may be floats or per-batch tensors ``[B]`` (a sweep in one batch);
    ``learning`` = 0 switches reflex learning off (the basic system), 1 on.
    """

    tau: float | Tensor = 1.0
    #: the sensory coupling strengths delta and epsilon of eqs (1)-(2) (float or ``[B]``)
    delta: float | Tensor = BVP_DELTA
    eps_coupling: float | Tensor = EPS_COUPLING
    #: how far eq (8) lowers z at mu = 1 (0.32: from 0.73 down to 0.41; float or ``[B]``)
    z_span: float | Tensor = 0.32
    period: float = PERIOD
    spindle_weight: float | Tensor = 0.6
    ib_sign: float | Tensor = -1.0
    amplitude: str = "rms"
    g: float | Tensor = 0.1
    reference_length: float | Tensor = 1.0
    scale_length: float | Tensor = 1.0
    ed_rule: str = "text"
    #: eq (10)'s factor between E_d's slow and fast time constants (5 as printed: 25T and 5T;
    #: float or ``[B]``); under the text's reading the slow direction is the fall
    ed_ratio: float | Tensor = 5.0
    initial_ed: float | Tensor = 0.1
    #: eq (10)'s fast time constant tau_E in CPG periods (5 as printed: tau_E = 5T; the authors'
    #: simulator: 1); with ``aspiration="two_level"`` the fast time of both levels
    ed_tau: float | Tensor = 5.0
    #: eq (9)'s tau_mu in CPG periods (1 as printed; the authors' simulator: 0.2)
    mu_tau: float | Tensor = 1.0
    #: mu(0) (the paper gives none: 0; the authors' simulator: 0.5)
    initial_mu: float | Tensor = 0.0
    aspiration: str = "eq10"
    #: E's leaky integration in CPG periods: ``None`` as printed (eq 23's tau_e = 5T; the speed
    #: performance E = ||v_bar|| of eqs 24-25); a value replaces eq (23)'s 5T, and for the speed
    #: performance low-passes ||v_bar|| once more with it (the authors' simulator: 1, its v_bar
    #: averaged over 5T as eq 25)
    e_tau: float | None = None
    #: the minimum aspiration of eq (10) (an addition; 0 = as printed): E_d relaxes towards
    #: max(E, ed_floor), so that it never decays onto a low-scoring stable pattern
    ed_floor: float | Tensor = 0.0
    eps_stable: float = EPS_STABLE
    learning: float | Tensor = 1.0
    learning_target: str = "alpha"
    learning_rule: str = "eq11"
    #: the bias's learning rate relative to the weights' (``learning_rule="lms"`` only)
    bias_rate: float | Tensor = 1.0
    #: bounded learning (additions; eq 11 as printed is unbounded): the pull towards the
    #: homosynaptic weights (1/s) and the bound on each weight row's norm, while learning is on
    weight_decay: float | Tensor = 0.0
    weight_bound: float | Tensor | None = None
    #: the Darwinian variant (beyond the paper, :mod:`neurobody.blocks.archive`): an archive of the
    #: ``archive_size`` best stable visits (0: none, the paper's single lineage) whose
    #: fitness-weighted combination of reflex weights (``archive_weighting`` ``"rank"`` or
    #: ``"softmax"``, selection pressure ``archive_pressure``) the weights relax towards while the
    #: system explores, at ``archive_pull`` per CPG period; visits shorter than
    #: ``archive_min_visit`` periods are not archived
    archive_size: int = 0
    archive_weighting: str = "rank"
    archive_pressure: float | Tensor = 1.0
    archive_pull: float | Tensor = 1.0
    archive_min_visit: float | Tensor = 0.0
    phase_definition: str = "angle"
    phase_offset: float | Tensor = math.pi
    performance: str = "landscape"
    #: the map's Gaussians (eq 20): ``K`` centres and heights, or per batch element ``[B, K, d]``
    #: and ``[B, K]`` tensors
    centers: tuple[tuple[float, ...], ...] | Tensor = PAPER_CENTERS
    heights: tuple[float, ...] | Tensor = PAPER_HEIGHTS
    variance: float = 0.4
    speed_scale: float | Tensor = 1.0
    #: a second low-pass on the speed performance (eqs 24-25) before eqs (9)-(10), its time
    #: constant in CPG periods (an addition that lifts the swimmer's stall,
    #: ``docs/robots_at_scale.md``; ``None``: E as printed)
    stroke_filter: float | None = None
    hold_pattern: bool = False
    #: hold the bifurcation parameter at this value (float or ``[B]``) instead of running the
    #: controller: Figure 4's landscape is mu = 0, Figure 3 sweeps it. No controller and no
    #: performance block are built then.
    fixed_mu: float | Tensor | None = None
    #: the step recipes use with this configuration (the paper's is 0.001)
    dt: float = 0.01
    #: the body's anchor distance in units of the rest length (1 = the printed geometry)
    prestretch: float | Tensor = 2.0
    #: the muscles' damping c of eq (15), for bodies built from the configuration (float or ``[B]``)
    damping: float | Tensor = 2.0

    @classmethod
    def printed(cls, **changes) -> PaperConfig:
        """The model exactly as printed: muscles at rest at the centre, +Ib in eq (4), |.| in
        eq (6), eq (10)'s printed Heaviside, dt = 0.001. It does not work (the mass never moves);
        it is here to show that."""
        return replace(cls(ib_sign=1.0, amplitude="abs", ed_rule="printed", dt=0.001, prestretch=1.0), **changes)

    @classmethod
    def working(cls, **changes) -> PaperConfig:
        """The working configuration: the readings that make the printed model move (anchors at
        twice the rest length, -Ib, eq 6 as RMS, eq 10 as the text says) with every printed
        parameter value. It gives claims (a) and (b); its basic system locks for good into a
        rotating wave (``docs/reproduction.md``). These are the class's defaults."""
        return replace(cls(), **changes)

    @classmethod
    def first_exploring(cls, **changes) -> PaperConfig:
        """The working configuration with the first departures found that make the paper's
        exploration go on (the mass-spring recipes' default before :meth:`exploring`; one basic
        system in eight still locks over 10^4 periods).

        Departures from the printed values (``docs/reproduction.md`` gives the screens that
        found each necessary): the coupling epsilon of eq (2) 0.044 (printed 0.022), the
        proprioceptive gain g of eq (17) 0.6 (0.1) and the muscle damping c of eq (15) 0.5 (2),
        which make the chaos at z = 0.41 wander over the whole torus instead of staying next
        to the waves; the map's hills B and C moved away from this model's two stable rotating
        waves (:data:`EXPLORING_WAVES`) until each scores 0.03 there (the paper's design rule
        for the map, :func:`~neurobody.analysis.lock.hills_away_from_waves`; printed positions
        (-1.9, 1.5) and (1.5, -1.9); :data:`FIRST_EXPLORING_CENTERS`); and a bound on the reflex
        weights' row norm (eq 11 as printed diverges with g = 0.6).
        """
        return replace(
            cls(
                eps_coupling=0.044,
                g=0.6,
                damping=0.5,
                centers=FIRST_EXPLORING_CENTERS,
                weight_bound=EXPLORING_WEIGHT_BOUND,
            ),
            **changes,
        )

    @classmethod
    def exploring(cls, **changes) -> PaperConfig:
        """Departures found by screening with which the search goes on (the recipes' default
        before the authors' readings; it met the mechanism test over 8 + 8 systems x 10^4 periods,
        but not over 16 + 16).

        :meth:`first_exploring`'s departures (epsilon 0.044, g 0.6, c 0.5, bounded weights) with
        B and C moved until each scores 0.01 at the waves at sigma^2 = :data:`EXPLORING_VARIANCE`
        (:data:`EXPLORING_CENTERS`) and eq (10)'s E_d falling 25 times slower than it rises
        (printed: 5). The ablation (``docs/reproduction.md``, "Ablation of the exploring preset")
        found each of these necessary over 16 + 16 systems x 10^4 periods, and two departures the
        preset had not: the Gaussians' sigma^2 0.5 (with the caption's 0.4 every basic system keeps
        exploring) and eq (11)'s error relative to the CPG drive (the same verdicts with the
        printed alpha), so both are as printed here; ``variance=0.5, learning_target="drive"``
        gives the preset the earlier reports ran.
        """
        return replace(cls.first_exploring(centers=EXPLORING_CENTERS, ed_ratio=EXPLORING_ED_RATIO), **changes)

    @classmethod
    def authors(cls, *groups: str, **changes) -> PaperConfig:
        """The working configuration (every printed value) with the readings of the first
        author's later simulator (:data:`AUTHORS_READINGS`; all three groups by default, or the
        named ones of ``"aspiration"``, ``"learning"``, ``"phase"``). None of these is the printed
        model: each is a reading with a source, named as such in every summary and figure title.

        Raises:
            ValueError: an unknown group.
        """
        unknown = set(groups) - set(AUTHORS_READINGS)
        if unknown:
            raise ValueError(
                f"unknown groups of the authors' readings {sorted(unknown)}; known: {list(AUTHORS_READINGS)}"
            )
        readings = {k: v for group in groups or AUTHORS_READINGS for k, v in AUTHORS_READINGS[group].items()}
        return replace(cls(**readings), **changes)

    def with_(self, **changes) -> PaperConfig:
        """A copy with some fields changed."""
        return replace(self, **changes)

    def departures(self) -> dict[str, dict]:
        """The fields whose values leave the model as printed (:meth:`printed`), each with the
        printed and the used value and its ``source``: ``"authors' simulator"`` (the value of
        :data:`AUTHORS_READINGS`), ``"text reading"`` (:data:`TEXT_READINGS`, where the printed
        model fails or is ambiguous) or ``"none"`` (a departure found by screening); per-batch
        tensors as lists. ``learning`` and ``fixed_mu`` (what a run does, not what the model is)
        and ``hold_pattern`` are left out."""
        printed = PaperConfig.printed().summary()
        mine = self.summary()
        skip = {"learning", "fixed_mu", "hold_pattern"}
        authors = {k: v for group in AUTHORS_READINGS.values() for k, v in group.items()}

        def source(k: str, v) -> str:
            if k in authors and v == authors[k]:
                return "authors' simulator"
            return "text reading" if k in TEXT_READINGS else "none"

        return {
            k: {"printed": printed[k], "used": v, "source": source(k, v)}
            for k, v in mine.items()
            if k not in skip and v != printed[k]
        }

    def unsourced(self) -> list[str]:
        """The departures without a source (found by screening): neither a reading of the text nor
        one of the authors' simulator."""
        return [k for k, d in self.departures().items() if d["source"] == "none"]

    def departure_note(self, width: int | None = 100) -> str:
        """:meth:`departures` for figure titles: each field and the value used (the map as "map
        moved"), the unsourced ones first, then the authors' readings, then the text's readings;
        wrapped to lines of at most ``width`` characters (``None``: one line)."""

        def short(v) -> str:
            return f"{v:.3g}" if isinstance(v, float) else str(v)

        groups = {"none": [], "authors' simulator": [], "text reading": []}
        for k, d in self.departures().items():
            groups[d["source"]].append("map moved" if k == "centers" else f"{k} {short(d['used'])}")
        labels = {
            "none": "departures without a source",
            "authors' simulator": "readings from the authors' simulator",
            "text reading": "readings of the text",
        }
        parts = [f"{labels[g]}: {', '.join(items)}" for g, items in groups.items() if items]
        note = "departures from the printed model: " + "; ".join(parts) if parts else "the model as printed"
        return note if width is None else textwrap.fill(note, width)

    @classmethod
    def from_summary(cls, summary: dict) -> PaperConfig:
        """The configuration :meth:`summary` describes (lists back to tuples or, for per-batch
        parameters, tensors).

        Raises:
            ValueError: an unknown field.
        """
        known = {f.name: f for f in fields(cls)}
        unknown = set(summary) - set(known)
        if unknown:
            raise ValueError(f"PaperConfig has no fields {sorted(unknown)}")

        def tuples(v):
            return tuple(tuples(x) for x in v) if isinstance(v, list) else v

        values = {}
        for k, v in summary.items():
            tensor_ok = "Tensor" in str(known[k].type)
            flat = isinstance(v, list) and all(isinstance(x, (int, float)) for x in v)
            values[k] = torch.tensor(v, dtype=torch.float64) if flat and tensor_ok and k != "heights" else tuples(v)
        return cls(**values)

    def summary(self) -> dict:
        """JSON-able fields (tensors as lists) for run metadata."""
        return {k: (v.tolist() if isinstance(v, Tensor) else v) for k, v in asdict(self).items()}


def _times(periods: float | Tensor, period: float) -> float | Tensor:
    """A time constant given in CPG periods, in seconds."""
    return periods * period


def paper_wires(config: PaperConfig) -> list[str]:
    """The wires of Figure 1 between the blocks named as in :func:`paper_circuit`."""
    wires = [
        "body.length -> afferents.length",
        "body.velocity -> afferents.velocity",
        "afferents.ia -> sam.ia",
        "afferents.ii -> sam.ii",
        "body.ib -> sam.ib",
        "cpg.x -> alpha.drive",
        "afferents.afferents -> alpha.afferents",
        "plasticity.weights -> alpha.weights",
        *(["plasticity.bias -> alpha.bias"] if config.learning_rule == "lms" else []),
        "alpha.alpha -> body.command",
        "cpg.x -> phase.x",
        "cpg.y -> phase.y",
        "afferents.afferents -> plasticity.afferents",
        ("alpha.alpha" if config.learning_target == "alpha" else "cpg.x") + " -> plasticity.target",
    ]
    if not config.hold_pattern:
        wires.append("sam.I -> cpg.I")
    if config.fixed_mu is not None:
        return wires
    wires += ["controller.z -> cpg.z", "controller.mu -> plasticity.mu", "performance.E -> controller.E"]
    if config.archive_size:
        wires += [
            "controller.mu -> archive.mu",
            "performance.E -> archive.E",
            "plasticity.weights -> archive.weights",
            "archive.target -> plasticity.pull_target",
            "archive.filled -> plasticity.pull_on",
        ]
    if config.performance == "landscape":
        wires += ["phase.phi -> performance.phi", "phase.valid -> performance.valid"]
    else:
        wires.append("body.com_vel -> performance.com_vel")
    return wires


def paper_circuit(body: NativeBody, config: PaperConfig | None = None, initial_phase: float | Tensor = 0.0) -> Circuit:
    """The paper's architecture around a native ``body`` with N muscles.

    Args:
        body: a :class:`~neurobody.body.NativeBody` (e.g. ``bodies.MassSpring``).
        config: the parameters and readings; :class:`PaperConfig` () by default.
        initial_phase: each CPG's starting phase on the isolated limit cycle: a float, ``[B]`` or
            ``[B, N]`` (Figure 4's grid passes ``[B, N]``).

    Returns:
        A circuit with blocks ``body, afferents, sam, cpg, alpha, plasticity, controller, phase,
        performance`` (and ``archive`` with ``config.archive_size``). With ``config.hold_pattern``
        the CPGs' sensory input is disconnected (section 4.4), so the phase pattern is held while
        the reflexes learn.
    """
    config = config or PaperConfig()
    for name, value, options in (
        ("learning_target", config.learning_target, ("alpha", "drive")),
        ("performance", config.performance, ("landscape", "speed")),
        ("learning_rule", config.learning_rule, LEARNING_RULES),
        ("aspiration", config.aspiration, ASPIRATIONS),
    ):
        if value not in options:
            raise ValueError(f"PaperConfig.{name} must be one of {options}, got {value!r}")
    if config.learning_rule == "lms" and config.learning_target != "drive":
        raise ValueError(
            "PaperConfig.learning_rule='lms' learns the CPG output: it needs learning_target='drive',"
            f" got {config.learning_target!r}"
        )
    if config.e_tau is not None and not config.e_tau > 0:
        raise ValueError(f"PaperConfig.e_tau (periods) must be > 0 or None, got {config.e_tau!r}")
    if config.e_tau is not None and config.stroke_filter is not None:
        raise ValueError(
            "PaperConfig.e_tau and stroke_filter both low-pass the speed performance a second time: set one,"
            f" got e_tau={config.e_tau!r} and stroke_filter={config.stroke_filter!r}"
        )
    if config.stroke_filter is not None and (config.performance != "speed" or not config.stroke_filter > 0):
        raise ValueError(
            "PaperConfig.stroke_filter (periods) must be > 0 and needs performance='speed', got"
            f" {config.stroke_filter!r} with performance={config.performance!r}"
        )
    if config.archive_size and config.fixed_mu is not None:
        raise ValueError(
            "PaperConfig.archive_size archives visits of the stable regime, which a fixed mu has none of:"
            f" set fixed_mu=None or archive_size=0, got fixed_mu={config.fixed_mu!r}"
        )
    n = body.n_muscles
    lms = config.learning_rule == "lms"
    tau_h = 5 * config.period
    if config.performance == "landscape":
        dim = torch.as_tensor(config.centers).shape[-1]
        if dim != n - 1:
            raise ValueError(
                f"the landscape has {dim}-D centers but {n} muscles give {n - 1} phase differences;"
                " pass centers of that dimension or use performance='speed'"
            )
        tau_e = (5.0 if config.e_tau is None else config.e_tau) * config.period
        performance = LandscapePerformance(
            centers=config.centers, heights=config.heights, variance=config.variance, tau_e=tau_e
        )
    else:
        second = config.e_tau if config.stroke_filter is None else config.stroke_filter
        stroke = None if second is None else second * config.period
        performance = SpeedPerformance(
            dim=body.com_dim, tau_e=5 * config.period, scale=config.speed_scale, tau_stroke=stroke
        )
    blocks = {
        "body": body,
        "afferents": MuscleAfferents(n, reference_length=config.reference_length, scale_length=config.scale_length),
        "sam": SAM(
            n, tau_h=tau_h, ib_sign=config.ib_sign, spindle_weight=config.spindle_weight, amplitude=config.amplitude
        ),
        "cpg": CPG(
            n,
            tau=config.tau,
            delta=config.delta,
            eps_coupling=config.eps_coupling,
            initial_phase=initial_phase,
            phase_offset=config.phase_offset,
        ),
        "alpha": AlphaMotorNeuron(n, g=config.g, feedback="error" if lms else "eq17"),
        "plasticity": ReflexPlasticity(
            n,
            tau_h=tau_h,
            tau_eta=config.period,
            eps_stable=config.eps_stable,
            gain=config.learning,
            decay=config.weight_decay,
            max_norm=config.weight_bound,
            rule=config.learning_rule,
            bias_rate=config.bias_rate,
            pull=config.archive_pull / config.period if config.archive_size else None,
        ),
        "phase": PhaseMonitor(n, definition=config.phase_definition, offset=config.phase_offset),
    }
    constants: dict[str, float | Tensor] = {}
    if config.fixed_mu is None:
        blocks["controller"] = BifurcationController(
            period=config.period,
            eps_stable=config.eps_stable,
            z_span=config.z_span,
            ed_rule=config.ed_rule,
            ed_ratio=config.ed_ratio,
            initial_ed=config.initial_ed,
            ed_floor=config.ed_floor,
            aspiration=config.aspiration,
            initial_mu=config.initial_mu,
            tau_mu=_times(config.mu_tau, config.period),
            tau_e=_times(config.ed_tau, config.period),
        )
        blocks["performance"] = performance
        if config.archive_size:
            blocks["archive"] = VisitArchive(
                n,
                config.archive_size,
                eps_stable=config.eps_stable,
                weighting=config.archive_weighting,
                pressure=config.archive_pressure,
                min_visit=_times(config.archive_min_visit, config.period),
            )
    else:
        mu = as_parameter(config.fixed_mu, "fixed_mu")
        constants["cpg.z"] = z_of_mu(mu, config.eps_stable, z_span=as_parameter(config.z_span, "z_span"))
        constants["plasticity.mu"] = mu
    disconnected = ["cpg.I"] if config.hold_pattern else []
    return Circuit(blocks, paper_wires(config), constants=constants, disconnected=disconnected)


#: The named configurations: ``authors`` (the printed values with the authors' later readings),
#: ``exploring`` (the mass-spring recipes' default), ``first_exploring``
#: (its predecessor, in which one basic system in eight locks), ``working`` (the printed values
#: with the readings that make the model move) and ``printed``.
PRESETS = {
    "authors_aspiration": functools.partial(PaperConfig.authors, "aspiration"),
    "authors_aspiration_learning": functools.partial(PaperConfig.authors, "aspiration", "learning"),
    "authors": PaperConfig.authors,
    "exploring": PaperConfig.exploring,
    "first_exploring": PaperConfig.first_exploring,
    "working": PaperConfig.working,
    "printed": PaperConfig.printed,
}


def with_settings(config: PaperConfig, settings: list[str]) -> PaperConfig:
    """``config`` with ``FIELD=JSON`` settings applied (the recipes' ``--set``), e.g. ``g=0.1`` or
    ``centers=[[-1.4,-1.3],[-1.9,1.5],[1.5,-1.9],[1.8,1.8]]`` (lists become tuples).

    Raises:
        ValueError: a setting without ``=``, an unknown field or a value that is not JSON.
    """
    known = {f.name for f in fields(PaperConfig)}
    changes = {}
    for item in settings:
        name, sep, text = item.partition("=")
        if not sep:
            raise ValueError(f"a setting must read FIELD=JSON, got {item!r}")
        if name not in known:
            raise ValueError(f"PaperConfig has no field {name!r}; fields: {', '.join(sorted(known))}")
        try:
            value = json.loads(text)
        except json.JSONDecodeError as err:
            raise ValueError(f"the value of {name} is not JSON: {text!r} ({err})") from None

        def tuples(v):
            return tuple(tuples(x) for x in v) if isinstance(v, list) else v

        changes[name] = tuples(value)
    return config.with_(**changes)
