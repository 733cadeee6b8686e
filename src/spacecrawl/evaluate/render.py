"""Offscreen pictures and videos of the simulation (MuJoCo renderer; OSMesa or EGL headless)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from spacecrawl.errors import SpacecrawlError


def _renderer(model, width: int = 960, height: int = 720):
    os.environ.setdefault("MUJOCO_GL", "osmesa")
    try:
        import mujoco

        return mujoco.Renderer(model, height=height, width=width)
    except Exception as e:  # the GL backends raise a variety of types
        raise SpacecrawlError(
            f"no offscreen renderer available ({type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}); "
            "install OSMesa (apt-get install libosmesa6) and set MUJOCO_GL=osmesa") from None


def render_frame(model, data, width: int = 960, height: int = 720, distance: float = 3.2) -> np.ndarray:
    import mujoco

    r = _renderer(model, width, height)
    cam = mujoco.MjvCamera()
    cam.lookat[:] = data.xpos[model.body("body").id] - np.array([0, 0, 0.3])
    cam.distance, cam.azimuth, cam.elevation = distance, 135.0, -25.0
    r.update_scene(data, camera=cam)
    img = r.render()
    r.close()
    return img


def save_png(img: np.ndarray, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    plt.imsave(path, img)


def render_nominal(desc, path: Path) -> None:
    import mujoco

    from spacecrawl.robot.model_builder import build_model, nominal_qpos

    model = build_model(desc)
    data = mujoco.MjData(model)
    data.qpos[:] = nominal_qpos(model, desc)
    mujoco.mj_forward(model, data)
    save_png(render_frame(model, data), path)
