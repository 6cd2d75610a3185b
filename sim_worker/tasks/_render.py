"""Offscreen pictures of an episode (MUJOCO_GL=egl or osmesa on a machine without a display)."""

from __future__ import annotations

import os
from collections.abc import Sequence

import mujoco


def save_frame(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    path: str,
    lookat: Sequence[float],
    distance: float,
    azimuth: float = 135.0,
    elevation: float = -20.0,
) -> str:
    """Give the path of a 640×480 PNG of the scene in `data`, seen from a free camera."""
    import matplotlib.image

    if not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY"):
        raise RuntimeError(
            "offscreen rendering needs MUJOCO_GL=egl or MUJOCO_GL=osmesa set before mujoco "
            "is imported (and Debian's libegl1 or libosmesa6 installed)"
        )
    camera = mujoco.MjvCamera()
    camera.lookat[:] = lookat
    camera.distance = distance
    camera.azimuth = azimuth
    camera.elevation = elevation
    renderer = mujoco.Renderer(model, height=480, width=640)
    try:
        renderer.update_scene(data, camera=camera)
        pixels = renderer.render()
    finally:
        renderer.close()
    directory = os.path.dirname(path)
    if directory:
        os.makedirs(directory, exist_ok=True)
    matplotlib.image.imsave(path, pixels)
    return path
