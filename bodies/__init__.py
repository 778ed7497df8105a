"""Bodies for neurobody.

* :mod:`bodies.massspring` -- the paper's mass-spring (eqs 13-16), a native ODE block integrated
  in the same RK4 state as the neurons;
* :mod:`bodies.mujoco` -- any MJCF model with antagonistic muscle pairs, an external body
  advanced by MuJoCo; :mod:`bodies.swimmer` (section 4.5.1), :mod:`bodies.quadruped`
  (section 4.6) and :mod:`bodies.suite` (dm_control's suite models) build on it. They import
  dm_control, so they are not imported here;
* :mod:`bodies.torchrl_body` -- any TorchRL environment with continuous actions (dm_control's
  ``cheetah`` through ``DMControlEnv``) as an external body, its joints driven by the paper's
  muscles through a declared map.

MuJoCo picks its OpenGL backend once, when it is first imported (by dm_control, torchrl or
``bodies.mujoco``); this package, imported before any of its modules, makes headless EGL the
default there, the one place ``MUJOCO_GL`` is set (``MUJOCO_GL=osmesa`` or ``glfw`` overrides it).
"""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from .massspring import MassSpring  # noqa: E402

__all__ = ["MassSpring"]
