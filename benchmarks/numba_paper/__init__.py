"""A hand-written numba reference of the paper's full closed loop on the N-muscle mass-spring.

Shim & Husbands (2015), sections 3 and 4.1: per muscle ``i`` a CPG (eqs 1-3), a sensor adaptation
module (SAM, eqs 4-7), an alpha motor neuron (eq 17) with plastic afferent weights (eqs 11-12),
spindle afferents (eqs 18-19) and a spring-damper muscle (eqs 13-16); globally the performance
landscape (eqs 20-23) and the bifurcation controller (eqs 8-10). Everything is float64 and
advanced together with the classical RK4 method at a fixed ``dt``; after every step a discrete
update measures the CPG phase differences when CPG 1 crosses its zero phase.

It is written plainly from the equations, independently of the torch blocks, as the baseline the
step-rate benchmarks compare against and as a trajectory to check the block circuit against.

The "working" configuration (the defaults of :func:`make_params`), where it departs from or
completes the paper's print:

* the Golgi term enters the SAM's raw signal with a minus sign, ``s = -S^Ib + 0.6 (S^Ia + S^II)``
  (eq 4 prints ``+S^Ib``; parameter ``ib_gain``);
* ``tau_d = 5T`` while ``E > E_d`` and ``25T`` otherwise (the text's "rate of decrease five-fold
  lower than the rate of increase"; eq 10 prints the opposite assignment);
* eq (6)'s square root of the squared deviation is the root of its running mean ``Iq``;
* the muscles are pre-stretched: anchors at distance 2 for rest length 1 (see
  ``bodies/massspring.py`` for why the literal distance 1 leaves the mass at rest);
* the performance ``P`` is 0 until the first phase measurement (``valid``).

Flat state layout, one row per system (``state`` is ``[B, D]``, ``D = 2 N^2 + 11 N + 8``), all
continuous variables first (the RK4 part, ``D_c = 2 N^2 + 10 N + 8`` entries), then the discrete
ones (changed only by the phase update). With ``o = offsets(N)``:

====================  ==============================  ===========================================
name                  index                           meaning
====================  ==============================  ===========================================
``pos``               ``0, 1``                        mass position (eq 13)
``vel``               ``2, 3``                        mass velocity (eq 14)
``x``                 ``4 .. 4+N``                    centred CPG state ``x_i^cpg`` (eqs 1, 3)
``y``                 ``o.y .. +N``                   centred CPG state ``y_i^cpg`` (eqs 2, 3)
``A``                 ``o.A .. +N``                   SAM gain exponent (eq 6)
``B``                 ``o.B .. +N``                   SAM offset (eq 7)
``s_mean``            ``o.sm .. +N``                  low-passed raw signal ``s`` (eq 5)
``I_mean``            ``o.Im .. +N``                  low-passed ``I(s)`` (eqs 6-7)
``I_sq``              ``o.Iq .. +N``                  low-passed ``(I - I_mean)^2`` (eq 6)
``mu``                ``o.mu``                        bifurcation parameter (eq 9)
``E_d``               ``o.Ed``                        desired performance (eq 10)
``E``                 ``o.E``                         performance (eq 23)
``eta``               ``o.eta``                       learning rate (eq 12)
``W``                 ``o.W .. +2N^2``                afferent weights ``W[i, p]``, row-major
                                                      ``[N, 2N]`` (eqs 11, 17)
``alpha_mean``        ``o.am .. +N``                  low-passed alpha (eq 11)
``S_mean``            ``o.Sm .. +2N``                 low-passed afferents ``S`` (eq 11)
``phi``               ``o.phi .. +N-1``               phase differences of CPGs 2..N to CPG 1
                                                      (discrete, held between updates)
``valid``             ``o.valid``                     1 once a phase measurement exists (discrete)
====================  ==============================  ===========================================

:func:`layout` gives the same table as ``name -> (start, shape)``; :func:`unpack` returns named
``[B, *shape]`` views, :func:`signals` the derived signals (lengths, afferents, alpha, I, ...);
:func:`from_framework` packs the framework's state into this layout (:data:`FRAMEWORK_NAMES`).
"""

from __future__ import annotations

from .equations import rhs, run, signals, work_arrays
from .parameters import (
    FRAMEWORK_NAMES,
    PAPER_CENTERS,
    PAPER_HEIGHTS,
    PARAM_NAMES,
    PERIOD,
    TWO_PI,
    anchors,
    from_framework,
    layout,
    make_params,
    offsets,
    state_size,
    unpack,
)
from .start import initial_state, limit_cycle_point, trajectory

__all__ = [
    "FRAMEWORK_NAMES",
    "PARAM_NAMES",
    "PAPER_CENTERS",
    "PAPER_HEIGHTS",
    "PERIOD",
    "TWO_PI",
    "anchors",
    "from_framework",
    "initial_state",
    "layout",
    "limit_cycle_point",
    "make_params",
    "offsets",
    "rhs",
    "run",
    "signals",
    "state_size",
    "trajectory",
    "unpack",
    "work_arrays",
]
