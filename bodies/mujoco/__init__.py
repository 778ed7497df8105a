"""A generic MuJoCo body driven by antagonistic muscle pairs (Shim & Husbands 2015, sections 4.5-4.6).

Any MJCF model becomes an :class:`~neurobody.body.ExternalBody` once a :class:`MuscleMap` names the
hinge or slide joints that carry an antagonistic pair of "torsional muscles" (section 4.5.1: the
angular version of the mass-spring muscle, eqs 15-16). Each muscle is a MuJoCo ``general``
actuator with affine gain and bias, so MuJoCo itself evaluates

    F = -s * (k0 + tanh(alpha)) * (L - r) - c * dL/dt        (eqs 15-16, k = k0 + tanh(alpha))

at every physics step (and every RK4 stage), with ``ctrl = tanh(alpha)``; ``s`` is a stiffness
scale that carries the paper's dimensionless stiffness to the body's units (N m / rad).

Muscle length (Figure 10's caption): on a joint of angle ``theta`` and neutral angle ``theta_n``
the pair's lengths are ``L = 2r - (theta - theta_n)`` (the *flexor*, which shortens as the angle
grows) and ``L = 2r + (theta - theta_n)`` (the *extensor*), so at the neutral angle both sit at
twice their rest angle ``r``, pre-stretched, and one lengthens while the other shortens. A
stiffer flexor turns the joint towards ``+r``, a stiffer extensor towards ``-r``: the pair moves
the joint within ``theta_n +/- r``.

A batch of ``B`` independent copies is stepped in C by one of three backends
(:mod:`bodies.mujoco.backends`): by default by the small C library of :mod:`bodies.mujoco.native`,
which a fused simulator also calls inside its own loop, so that the physics and the neural steps
of many control steps run in one compiled call.

The modules, one job each:

* :mod:`~bodies.mujoco.muscles` -- :class:`MuscleMap`, :class:`MuscleSpec`, the actuators they
  add and the :class:`MuscleIndex` of arrays that reads them;
* :mod:`~bodies.mujoco.model` -- MJCF files, XML strings, ``mjcf`` models and ``MjSpec`` in;
* :mod:`~bodies.mujoco.backends`, :mod:`~bodies.mujoco.native` -- stepping the copies;
* :mod:`~bodies.mujoco.damage` -- :class:`MuscleDamage` and its :class:`DamageSchedule`;
* :mod:`~bodies.mujoco.body` -- :class:`MujocoBody`;
* :mod:`~bodies.mujoco.render` -- frames of any MuJoCo simulation, and videos.
"""

from .backends import BodyUnstableError, default_backend
from .body import MujocoBody
from .damage import DamageSchedule, MuscleDamage
from .model import MJCFError, add_checker_floor
from .muscles import DEFAULT_REST_ANGLE, MuscleIndex, MuscleMap, MuscleMapError, MuscleSpec
from .native import NativeMuscles
from .render import FrameRenderer, write_video

__all__ = [
    "DEFAULT_REST_ANGLE",
    "BodyUnstableError",
    "DamageSchedule",
    "FrameRenderer",
    "MJCFError",
    "MujocoBody",
    "MuscleDamage",
    "MuscleIndex",
    "MuscleMap",
    "MuscleMapError",
    "MuscleSpec",
    "NativeMuscles",
    "add_checker_floor",
    "default_backend",
    "write_video",
]
