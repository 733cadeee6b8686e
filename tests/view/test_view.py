"""The browser viewer: what it reads from plan, tracking-run and faults folders, the geometry it
sends, the command's errors and lifetime, and (in headless Chromium) that the page draws the robot
and that moving the time slider moves it."""

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import mujoco
import numpy as np
import pytest

pytest.importorskip("viser", reason="the viewer extra is not installed (pip install -e '.[view]')")

from spacecrawl.cli import main  # noqa: E402
from spacecrawl.view.meshes import body_poses, robot_meshes, surface_mesh
from spacecrawl.view.recording import footholds, load_plan_recording, open_folder

DATA = Path(__file__).resolve().parents[1] / "data"
PLAN = DATA / "crawl-8s"
SCENE = np.s_[:, : int(0.6 * 1200)]  # the 3D scene's part of a screenshot (the panel is on the right)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("view") / "run"
    assert main(["track", str(PLAN), "--controller", "impedance", "--out", str(out), "--no-plots"]) == 0
    return out


def pad_positions(model, qpos):
    """(F, zeta, 3) the docking faces' world positions at each qpos."""
    data = mujoco.MjData(model)
    sites = [i for i in range(model.nsite) if model.site(i).name.endswith("_ee")]
    out = []
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        out.append(data.site_xpos[sites].copy())
    return np.array(out)


def test_a_plan_is_shown_posed_on_its_planned_pads():
    from spacecrawl.robot.model_builder import build_model

    rec = load_plan_recording(PLAN)
    assert rec.kind == "plan" and rec.ghost_qpos is None
    assert len(rec.t) == len(rec.qpos) and np.isclose(rec.t[-1], rec.plan.t[-1])
    assert np.allclose(np.diff(rec.t), 1 / 25, atol=1e-9)  # the viewer's frame rate
    model = build_model(rec.plan.robot, rec.plan.surface)
    names = [model.site(i).name for i in range(model.nsite) if model.site(i).name.endswith("_ee")]
    assert names == [f"{a}_ee" for a in rec.plan.arm_names]
    pads = pad_positions(model, rec.qpos)
    err = np.linalg.norm(pads - rec.ee_target, axis=-1)
    assert err[rec.docked].max() < 5e-3  # docked arms are solved onto their planned anchors
    assert np.allclose(rec.qpos[:, :3], rec.body_pos)


def test_footholds_are_one_per_contact_phase():
    contact = np.array([[1, 0], [1, 0], [0, 1], [1, 1], [1, 0]], bool)
    ee = np.arange(30, dtype=float).reshape(5, 2, 3)
    pts, arm = footholds(ee, contact)
    assert arm.tolist() == [0, 0, 1]
    assert np.array_equal(pts[0], ee[0, 0]) and np.array_equal(pts[1], ee[3, 0]) and np.array_equal(pts[2], ee[2, 1])


def test_the_robot_meshes_are_the_model_geoms():
    from spacecrawl.plan.track import load_track_plan
    from spacecrawl.robot.model_builder import ROBOT_GEOM_GROUP, build_model

    plan = load_track_plan(PLAN)
    model = build_model(plan.robot, plan.surface)
    meshes = robot_meshes(model, ROBOT_GEOM_GROUP)
    robot = [g for g in range(model.ngeom) if model.geom_bodyid[g] != 0 and model.geom_group[g] == ROBOT_GEOM_GROUP]
    assert len(meshes) == len(robot) and 0 not in {m.body for m in meshes}
    for g, m in zip(robot, meshes):
        # each mesh spans its geom's bounding radius about the geom's centre, in its body's frame
        r = np.linalg.norm(m.vertices - model.geom_pos[g], axis=1).max()
        assert abs(r - model.geom_rbound[g]) < 0.02 * model.geom_rbound[g] + 1e-4
    pos, quat = body_poses(model, np.stack([model.qpos0, model.qpos0]))
    assert pos.shape == (2, model.nbody, 3) and np.allclose(np.linalg.norm(quat, axis=-1), 1)
    V, F = surface_mesh(plan.surface)
    assert F.max() < len(V) and np.allclose(V[:, 2], plan.surface.height(V[:, 0], V[:, 1]), atol=1e-6)


def test_a_tracking_run_is_shown_beside_its_plan(run_dir):
    rec = open_folder(run_dir)["run"]()
    z = np.load(run_dir / "tracking.npz")
    assert rec.kind == "run" and rec.ghost_qpos is not None and rec.ghost_qpos.shape == rec.qpos.shape
    assert np.allclose(rec.qpos, z["qpos"][::2][: len(rec.qpos)])  # 50 Hz series at 25 frames per second
    engaged = int(z["dock_engaged"].sum())
    assert engaged > 0 and sum(e.what == "docked" for e in rec.events) == engaged
    assert all(a <= b for a, b in zip([e.t for e in rec.events], [e.t for e in rec.events][1:]))
    (_, series), = rec.curves.values()
    assert set(series) == {"body", *rec.plan.arm_names}
    assert np.isclose(series["body"].mean() / 1e3, json.loads((run_dir / "tracking.json").read_text())
                      ["mean_error_m"]["base"], rtol=1e-6)
    # docked pads carry force; the plan's ghost stays within centimetres of the achieved body
    assert np.linalg.norm(rec.force, axis=-1)[rec.docked].mean() > 0.1
    assert np.abs(rec.ghost_qpos[:, :3] - rec.qpos[:, :3]).max() < 0.05


def test_a_faults_folder_offers_each_of_its_runs(run_dir, tmp_path):
    for name in ("none", "impulse"):
        shutil.copytree(run_dir, tmp_path / name)
    (tmp_path / "faults.json").write_text(json.dumps({"plan": "crawl-8s", "faults": [
        {"name": "none"}, {"name": "impulse"}, {"name": "not-recorded"}]}))
    recs = open_folder(tmp_path)
    assert list(recs) == ["none", "impulse"]
    assert recs["impulse"]().qpos.shape[1] == np.load(run_dir / "tracking.npz")["qpos"].shape[1]


@pytest.mark.parametrize("make, why", [
    (lambda d: None, "nothing to view"),
    (lambda d: (d / "faults.json").write_text('{"faults": [{"name": "x"}]}'), "names no run"),
    (lambda d: ((d / "tracking.npz").write_bytes(b"x"), (d / "tracking.json").write_text("{}")), "plan_dir"),
    (lambda d: ((d / "tracking.npz").write_bytes(b"x"), (d / "tracking.json").write_text(
        json.dumps({"plan_dir": str(d / "gone")}))), "plan directory not found"),
    (lambda d: ((d / "tracking.npz").write_bytes(b"x"), (d / "tracking.json").write_text(
        json.dumps({"plan_dir": str(PLAN)}))), "tracking.npz is not readable"),
])
def test_a_folder_it_cannot_show_is_one_line(tmp_path, capsys, make, why):
    make(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["view", str(tmp_path), "--port", str(free_port())]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and why in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_track_view_opens_the_viewer_on_the_run_it_wrote(tmp_path, monkeypatch):
    import spacecrawl.view.commands as view_commands

    served = []
    monkeypatch.setattr(view_commands, "serve", lambda folder, **kw: served.append((Path(folder), kw)))
    out = tmp_path / "run"
    assert main(["track", str(PLAN), "--controller", "diffik", "--out", str(out), "--no-plots", "--view",
                 "--port", "8123"]) == 0
    assert served == [(out, {"port": 8123})] and (out / "tracking.npz").is_file()


def test_view_serves_the_page_until_interrupted(run_dir):
    port = free_port()
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    p = subprocess.Popen([sys.executable, "-m", "spacecrawl", "view", str(run_dir), "--port", str(port)],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        url, t_end = None, time.monotonic() + 120
        while url is None and time.monotonic() < t_end:
            line = p.stdout.readline()
            if not line:
                break
            if "open http://" in line:
                url = line.split("open ")[1].split()[0]
        assert url == f"http://127.0.0.1:{port}"
        page = urllib.request.urlopen(url, timeout=30).read().decode()
        assert "<html" in page.lower()
    finally:
        p.send_signal(signal.SIGINT)
        rest = p.communicate(timeout=60)[0]
    assert p.returncode == 0 and "stopped" in rest


# ---------------------------------------------------------------------- in a real browser
def browser_or_skip():
    from spacecrawl.view.browser import Browser, chromium_problem

    why = chromium_problem()
    if why is not None:
        pytest.skip(f"no headless browser here: {why}")
    return Browser()


def changed(a: np.ndarray, b: np.ndarray) -> int:
    """Pixels of the scene that differ between two screenshots."""
    return int(np.any(np.abs(a[SCENE].astype(int) - b[SCENE].astype(int)) > 8, axis=-1).sum())


@pytest.mark.slow
def test_the_browser_draws_the_robot_and_the_slider_moves_it(run_dir):
    """One browser, the plan folder and then the tracking run: each page draws the robot (the scene
    changes where it is hidden), and moving the time slider moves it."""
    from spacecrawl.view.commands import open_viewer

    with browser_or_skip() as b:
        for folder in (PLAN, run_dir):
            viewer = open_viewer(folder, port=free_port())
            try:
                b.open(viewer.url)
                assert viewer.wait_for_client(), f"the page of {folder} did not connect to the viewer"
                b.dismiss_notices()
                shown = b.settled()
                viewer.set_robot_visible(False)
                hidden = b.settled()
                viewer.set_robot_visible(True)
                again = b.settled()
                viewer.seek(4.0)
                moved = b.settled()
            finally:
                viewer.close()
            robot = changed(shown, hidden)
            assert robot > 2000, f"{folder}: the robot covers only {robot} pixels"  # ~2 % of the scene here
            assert hidden[SCENE].std() > 0  # the surface is drawn under it
            assert changed(shown, again) == 0  # the same scene again
            assert changed(shown, moved) > 0.2 * robot  # the slider moved the robot (pads, targets, arrows)
