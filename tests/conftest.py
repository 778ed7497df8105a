"""Shared by every test module: ``bodies`` is imported first, so that MuJoCo's headless OpenGL
default (``MUJOCO_GL=egl``, set in one place, ``bodies/__init__.py``) holds before any test module
imports mujoco, dm_control or torchrl."""

import bodies  # noqa: F401
