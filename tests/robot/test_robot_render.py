"""track --video's renderer: an H.264 MP4 that decodes, with the plan's markers drawn in the scene
(the frame changes where a marker is), small enough to share."""

from __future__ import annotations

import numpy as np
import pytest

from spacecrawl.errors import SpacecrawlError


def _video(tmp_path, markers: bool):
    import mujoco

    from spacecrawl.robot import load_robot
    from spacecrawl.robot.model_builder import build_model, nominal_qpos
    from spacecrawl.robot.render import render_video

    desc = load_robot("reference")
    model = build_model(desc)
    q = np.tile(nominal_qpos(model, desc), (12, 1))
    q[:, 0] = np.linspace(0.0, 0.1, len(q))  # the body moves along x
    data = mujoco.MjData(model)
    data.qpos[:] = q[0]
    mujoco.mj_forward(model, data)
    ee = np.array([data.site(f"{a}_ee").xpos for a in desc.arm_names])
    kw = {}
    if markers:
        body = np.column_stack([q[:, :2], np.full(len(q), 0.005)])
        kw = dict(plan_body=body, plan_ee=np.tile(ee, (len(q), 1, 1)), plan_path=body[::3])
    try:
        return render_video(model, q, tmp_path / ("m.mp4" if markers else "plain.mp4"), fps=25.0, width=320,
                            height=240, progress=False, **kw)
    except SpacecrawlError as e:  # no GL on this machine: the one-line message names the fix
        assert "renderer" in str(e)
        pytest.skip("no offscreen renderer")


def _frames(path):
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    return np.stack([np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader])


@pytest.mark.slow
def test_mp4_decodes_with_plan_markers(tmp_path):
    plain, marked = _video(tmp_path, False), _video(tmp_path, True)
    a, b = _frames(plain), _frames(marked)
    assert a.shape == b.shape and a.shape[0] == 12 and a.shape[1:] == (240, 320, 3)
    assert marked.stat().st_size < 1_000_000
    diff = np.abs(a.astype(int) - b.astype(int)).sum(-1) > 60
    assert diff.mean() > 0.001  # the markers are drawn ...
    assert diff.mean() < 0.2  # ... and the robot is still the picture
