"""Constants of Shim & Husbands (2015) shared by the neural blocks.

The BVP (extended FitzHugh-Nagumo) parameters are those of section 3.2; ``PERIOD``, ``P_BVP``,
``X_T`` and ``Y_T`` describe the isolated oscillator's limit cycle at ``z = Z_STABLE`` (see
:func:`neurobody.blocks.cpg.limit_cycle`, which recomputes them).
"""

from __future__ import annotations

__all__ = [
    "PERIOD",
    "EPS_STABLE",
    "EPS_COUPLING",
    "P_BVP",
    "X_T",
    "Y_T",
    "Z_STABLE",
    "Z_CHAOTIC",
    "BVP_A",
    "BVP_B",
    "BVP_C",
    "BVP_DELTA",
]

#: The isolated CPG's period in s (tau = 1, z = 0.73, I = 0), measured on the limit cycle of
#: eqs (1)-(3); the paper rounds it to T ~ 8.1 s (section 4.1).
PERIOD = 8.1128
#: The stability threshold epsilon of eqs (8) and (12): the system is "stable" when mu < 0.001.
EPS_STABLE = 0.001
#: The sensory coupling strength epsilon of eq (2).
EPS_COUPLING = 0.022
#: The mean square of the isolated BVP output at z = 0.73 (eq 6's p_bvp).
P_BVP = 1.3932
#: The offsets of eq (3) that centre the isolated oscillation on the origin.
X_T = -0.21387
Y_T = 0.72019
#: The control parameter z of the stable regime (eq 8 at mu = 0) and of maximal chaoticity.
Z_STABLE = 0.73
Z_CHAOTIC = 0.41
#: The fixed BVP parameters a, b, c and the afferent coupling delta of eqs (1)-(2).
BVP_A = 0.7
BVP_B = 0.675
BVP_C = 1.75
BVP_DELTA = 0.013
