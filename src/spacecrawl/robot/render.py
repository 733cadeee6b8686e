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


def renderer_problem() -> str | None:
    """Why no offscreen renderer can be made here (None when one can): lets a caller skip a video
    with a note instead of failing after the work it was to show."""
    import mujoco

    try:
        r = _renderer(mujoco.MjModel.from_xml_string("<mujoco/>"), 64, 48)
        r.close()
        return None
    except SpacecrawlError as e:
        return str(e)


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


PATH_RGBA = (0.95, 0.75, 0.1, 0.9)  # the planned body path
TARGET_RGBA = (0.2, 0.6, 1.0, 0.35)  # the planned EE positions at the current time (translucent)
PATH_EVERY_S = 0.25  # s between the planned body path's dots
VIDEO_QUALITY = 5  # imageio-ffmpeg's 0-10 scale: about 1 MB for 20 s at 640x480 here


def render_video(model, qpos: np.ndarray, path: Path, fps: float, docked: np.ndarray | None = None,
                 width: int = 640, height: int = 480, progress: bool = True,
                 plan_body: np.ndarray | None = None, plan_ee: np.ndarray | None = None,
                 plan_path: np.ndarray | None = None) -> Path:
    """Render a recorded run (qpos per frame, (K, nq)) to DIR/NAME.mp4 (H.264, imageio-ffmpeg) or,
    for a .gif path, an animated GIF (Pillow).

    The camera follows the body. docked: optional (K, zeta) flags, drawn by colouring the pads.
    plan_body (K, 3) and plan_ee (K, zeta, 3): the plan's body and EE targets at each frame, drawn as
    markers (translucent spheres around the pads for the EEs); plan_path (P, 3): the whole planned
    body path, drawn as a dotted line (the caller puts both body markers on the ground, where the
    body does not hide them)."""
    import time

    import mujoco

    r = _renderer(model, width, height)
    data = mujoco.MjData(model)
    cam = mujoco.MjvCamera()
    cam.distance, cam.azimuth, cam.elevation = 3.4, 135.0, -25.0
    pads = [model.geom(f"{a}_pad").id for a in _arm_names(model)]
    base_rgba = model.geom_rgba[pads].copy() if pads else None
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sink = _FrameSink(path, width, height, fps)
    t0 = time.perf_counter()
    try:
        for k, q in enumerate(qpos):
            data.qpos[:] = q
            mujoco.mj_forward(model, data)
            if docked is not None and pads:
                model.geom_rgba[pads] = np.where(docked[k][:, None], [0.1, 0.8, 0.2, 1.0], base_rgba)
            cam.lookat[:] = data.xpos[model.body("body").id] - np.array([0, 0, 0.3])
            r.update_scene(data, camera=cam)
            if plan_path is not None:
                for p in plan_path:
                    _marker(r.scene, p, 0.012, PATH_RGBA)
            if plan_body is not None:
                _marker(r.scene, plan_body[k], 0.04, PATH_RGBA)
            if plan_ee is not None:
                for p in plan_ee[k]:
                    _marker(r.scene, p, 0.07, TARGET_RGBA)
            sink.add(r.render())
            if progress and (k + 1) % 50 == 0:
                rate = (k + 1) / (time.perf_counter() - t0)
                print(f"  video frame {k + 1}/{len(qpos)}  ({rate:.0f} fps, ETA {(len(qpos) - k - 1) / rate:.0f} s)",
                      flush=True)
    finally:
        r.close()
        if base_rgba is not None:
            model.geom_rgba[pads] = base_rgba
        sink.close()
    return path


def _marker(scene, pos: np.ndarray, radius: float, rgba: tuple) -> None:
    """A sphere added to the rendered scene only (not to the model): a plan target."""
    import mujoco

    if scene.ngeom >= scene.maxgeom:
        return
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_SPHERE, np.array([radius, 0.0, 0.0]),
                        np.asarray(pos, float), np.eye(3).ravel(), np.asarray(rgba, np.float32))
    scene.ngeom += 1


class _FrameSink:
    """MP4 through imageio-ffmpeg (its own ffmpeg binary comes with the wheel), GIF through Pillow."""

    def __init__(self, path: Path, width: int, height: int, fps: float):
        self.path, self.fps = path, fps
        self.gif = path.suffix.lower() == ".gif"
        self.frames: list = []
        if not self.gif:
            try:
                import imageio_ffmpeg
            except ImportError:
                raise SpacecrawlError("MP4 video needs imageio-ffmpeg (pip install imageio-ffmpeg)") from None
            self.writer = imageio_ffmpeg.write_frames(str(path), (width, height), fps=fps, codec="libx264",
                                                      pix_fmt_out="yuv420p", quality=VIDEO_QUALITY,
                                                      macro_block_size=8, ffmpeg_log_level="error")
            self.writer.send(None)  # start the encoder

    def add(self, img: np.ndarray) -> None:
        if self.gif:
            from PIL import Image
            self.frames.append(Image.fromarray(img))
        else:
            self.writer.send(np.ascontiguousarray(img))

    def close(self) -> None:
        if self.gif:
            if self.frames:
                self.frames[0].save(self.path, save_all=True, append_images=self.frames[1:],
                                    duration=int(round(1000 / self.fps)), loop=0, optimize=False)
        else:
            self.writer.close()


def _arm_names(model) -> list[str]:
    return [model.body(i).name[: -len("_pad")] for i in range(model.nbody) if model.body(i).name.endswith("_pad")]
