"""MJCF models in: a file, an XML string, a ``dm_control.mjcf`` model or an ``MjSpec``, parsed and
compiled with MuJoCo's message and the source on failure; and a floor for the bodies built here."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import mujoco
from dm_control import mjcf

__all__ = ["INTEGRATORS", "MJCFError", "ModelSource", "add_checker_floor", "compile_spec", "load_spec"]

#: The integrators a body may name (lower case), as MuJoCo's enum.
INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}

#: What :func:`load_spec` takes.
ModelSource = str | os.PathLike | mjcf.RootElement | mujoco.MjSpec


class MJCFError(ValueError):
    """An MJCF model that fails to parse or compile; the message is MuJoCo's, with the source."""


def load_spec(model: ModelSource, assets: dict | None) -> tuple[mujoco.MjSpec, str]:
    """Parse ``model`` into an ``MjSpec`` (a copy where it is one); return it with a description
    of the source. ``assets`` are files the MJCF refers to (``{name: bytes}``).

    Raises:
        FileNotFoundError: a path that names no file.
        MJCFError: MuJoCo could not parse the model.
    """
    assets = dict(assets or {})
    if isinstance(model, mujoco.MjSpec):
        return model.copy(), "the given MjSpec"
    if isinstance(model, mjcf.RootElement):
        source = f"the dm_control.mjcf model {model.model!r}"
        xml, assets = model.to_xml_string(), {**model.get_assets(), **assets}
    elif isinstance(model, (str, os.PathLike)) and not str(model).lstrip().startswith("<"):
        path = Path(model)
        if not path.is_file():
            raise FileNotFoundError(f"no MJCF file at {path}")
        source = f"the MJCF file {path}"
        try:
            return mujoco.MjSpec.from_file(str(path), assets=assets), source
        except ValueError as err:
            raise MJCFError(f"MuJoCo could not parse {source}:\n{err}") from err
    elif isinstance(model, str):
        source, xml = "the MJCF XML string", model
    else:
        raise TypeError(f"model must be a path, an XML string, an MjSpec or an mjcf.RootElement, got {type(model)}")
    try:
        return mujoco.MjSpec.from_string(xml, assets=assets), source
    except ValueError as err:
        raise MJCFError(f"MuJoCo could not parse {source}:\n{err}\n--- source ---\n{_excerpt(xml)}") from err


def _excerpt(xml: str, lines: int = 40) -> str:
    text = xml.splitlines()
    return "\n".join(text[:lines] + ([f"... ({len(text) - lines} more lines)"] if len(text) > lines else []))


def compile_spec(spec: mujoco.MjSpec, source: str) -> mujoco.MjModel:
    """``spec`` compiled; an :class:`MJCFError` naming ``source`` where MuJoCo refuses it."""
    try:
        return spec.compile()
    except ValueError as err:
        raise MJCFError(f"MuJoCo could not compile {source}:\n{err}") from err


def add_checker_floor(
    root: mjcf.RootElement,
    rgb1: Sequence[float],
    rgb2: Sequence[float],
    repeat: float,
    size: float,
    light_height: float,
    **floor: object,
) -> None:
    """A checkered floor plane of half-size ``size`` and a light overhead (for the eye, and for
    contacts where ``floor`` sets them); ``floor`` goes to the floor geom (e.g. ``pos``, ``contype``)."""
    root.asset.add("texture", name="grid", type="2d", builtin="checker", rgb1=rgb1, rgb2=rgb2, width=300, height=300)
    root.asset.add("material", name="grid", texture="grid", texrepeat=(repeat, repeat), reflectance=0.1)
    root.worldbody.add("light", pos=(0, 0, light_height), dir=(0, 0, -1), directional=True)
    root.worldbody.add("geom", name="floor", type="plane", size=(size, size, 0.1), material="grid", **floor)
