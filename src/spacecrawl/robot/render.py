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


def render_video(model, qpos: np.ndarray, path: Path, fps: float, docked: np.ndarray | None = None,
                 width: int = 640, height: int = 480, progress: bool = True) -> Path:
    """Render a recorded run (qpos per frame, (K, nq)) to an animated GIF (Pillow, no ffmpeg needed).

    The camera follows the body. docked: optional (K, zeta) flags, drawn by colouring the pads.
    """
    import time

    import mujoco
    from PIL import Image

    r = _renderer(model, width, height)
    data = mujoco.MjData(model)
    cam = mujoco.MjvCamera()
    cam.distance, cam.azimuth, cam.elevation = 3.4, 135.0, -25.0
    pads = [model.geom(f"{a}_pad").id for a in _arm_names(model)]
    base_rgba = model.geom_rgba[pads].copy() if pads else None
    frames, t0 = [], time.perf_counter()
    for k, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        if docked is not None and pads:
            model.geom_rgba[pads] = np.where(docked[k][:, None], [0.1, 0.8, 0.2, 1.0], base_rgba)
        cam.lookat[:] = data.xpos[model.body("body").id] - np.array([0, 0, 0.3])
        r.update_scene(data, camera=cam)
        frames.append(Image.fromarray(r.render()))
        if progress and (k + 1) % 50 == 0:
            rate = (k + 1) / (time.perf_counter() - t0)
            print(f"  video frame {k + 1}/{len(qpos)}  ({rate:.0f} fps, ETA {(len(qpos) - k - 1) / rate:.0f} s)",
                  flush=True)
    r.close()
    if base_rgba is not None:
        model.geom_rgba[pads] = base_rgba
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(round(1000 / fps)), loop=0,
                   optimize=False)
    return path


def _arm_names(model) -> list[str]:
    return [model.body(i).name[: -len("_pad")] for i in range(model.nbody) if model.body(i).name.endswith("_pad")]
