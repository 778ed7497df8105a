"""Offscreen frames of any MuJoCo simulation, with trails drawn into the scene, and videos of them.

:class:`FrameRenderer` needs only an ``MjModel`` and an ``MjData``, so a body that is not a
:class:`~bodies.mujoco.MujocoBody` (dm_control's physics under :mod:`bodies.torchrl_body`:
``physics.model.ptr``, ``physics.data.ptr``) renders the same way. Headless rendering needs
``MUJOCO_GL=egl`` (or ``osmesa``) set before MuJoCo is first imported, which importing
:mod:`bodies` does.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Sequence
from pathlib import Path

import mujoco
import numpy as np

__all__ = ["FrameRenderer", "add_polyline", "write_video"]

# the costly parts of a frame under software GL
_EFFECTS = (mujoco.mjtRndFlag.mjRND_REFLECTION, mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_SKYBOX)


class FrameRenderer:
    """RGB frames of simulations of ``model``, one ``mujoco.Renderer`` (a GL context) per frame
    size, kept until :meth:`close`."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}

    def render(
        self,
        data: mujoco.MjData,
        width: int = 640,
        height: int = 480,
        camera: str | int | None = None,
        trails: Sequence[np.ndarray] = (),
        trail_colours: Sequence[Sequence[float]] | None = None,
        trail_width: float = 2.0,
        effects: bool = True,
    ) -> np.ndarray:
        """An RGB frame ``[height, width, 3]`` (uint8) of ``data``.

        ``camera`` is a camera name or id of the model, or ``None`` for MuJoCo's free camera.
        ``trails`` are polylines ``[T, 3]`` in world coordinates (e.g. past fin-tip or foot
        positions, Figures 13 and 16) drawn into the scene as lines ``trail_width`` pixels wide,
        each in its colour of ``trail_colours`` (RGBA). ``effects=False`` turns reflections,
        shadows and the skybox off: with software GL (Mesa) a frame then renders about ten
        times faster.

        Raises:
            RuntimeError: no GL context could be created (``MUJOCO_GL``).
        """
        key = (int(width), int(height))
        if key not in self._renderers:
            try:
                self._renderers[key] = mujoco.Renderer(self.model, height=key[1], width=key[0])
            except Exception as err:
                raise RuntimeError(
                    f"could not create a MuJoCo renderer (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r}); headless "
                    "rendering needs MUJOCO_GL=egl (or osmesa) set before mujoco is first imported"
                ) from err
        renderer = self._renderers[key]
        renderer.update_scene(data, camera=-1 if camera is None else camera)
        for flag in _EFFECTS:
            renderer.scene.flags[flag] = effects
        colours = trail_colours or [(1.0, 0.2, 0.2, 1.0)] * len(trails)
        for points, rgba in zip(trails, colours, strict=True):
            add_polyline(renderer.scene, np.asarray(points, dtype=np.float64), rgba, trail_width)
        return renderer.render()

    def close(self) -> None:
        """Release the renderers' GL contexts."""
        for renderer in self._renderers.values():
            renderer.close()
        self._renderers.clear()


def add_polyline(scene: mujoco.MjvScene, points: np.ndarray, rgba: Sequence[float], width: float) -> None:
    """Append the segments of ``points [T, 3]`` to ``scene`` as lines ``width`` pixels wide (as
    many as it has room for)."""
    rgba = np.asarray(rgba, dtype=np.float32)
    for a, b in zip(points[:-1], points[1:], strict=True):
        if scene.ngeom >= scene.maxgeom:
            return
        if not np.linalg.norm(b - a) > 0:
            continue
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3), np.zeros(9), rgba)
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_LINE, width, a, b)
        scene.ngeom += 1


def write_video(path: str | os.PathLike, frames: Iterable[np.ndarray], fps: float = 30.0) -> Path:
    """Write RGB frames (``[H, W, 3]`` uint8, as :meth:`FrameRenderer.render` gives) to an MP4
    (or GIF) file with imageio."""
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with imageio.get_writer(path, fps=fps) as writer:
        for frame in frames:
            writer.append_data(np.asarray(frame))
    return path
