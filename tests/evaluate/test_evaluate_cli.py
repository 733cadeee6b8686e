"""`spacecrawl track` end to end through spacecrawl.cli.main: outputs, keys, one-line errors."""

import json

import numpy as np
import pytest

from spacecrawl.cli import main
from spacecrawl.plan.file import Plan, save_plan
from spacecrawl.robot import load_robot
from synthetic_plans import crawl_plan

ISSUE_KEYS = {"controller", "plan", "mean_error_m", "max_error_m", "mean_orientation_error_rad", "body_collision",
              "dock_breakaways", "peak_dock_force_N", "final_base_error_m", "sim_time_s", "wall_time_s", "plan_dir"}


def _save(robot: str, path):
    p = crawl_plan(load_robot(robot), T=3.0, dx=0.05, swing=0.5)
    K = len(p.t)
    plan = Plan(t=p.t, base_pos=p.base_pos, base_euler=p.base_euler, base_vel=p.base_vel, base_acc=p.base_acc,
                base_omega=p.base_omega, thrust_body=p.thrust_body, thrusters=np.zeros((K, 6)), ee_pos=p.ee_pos,
                ee_force=p.ee_force, contact=p.contact, arm_names=p.arm_names, robot=robot,
                surface={"type": "flat"})
    return save_plan(plan, path)


@pytest.fixture(scope="module")
def plan_dir(tmp_path_factory):
    return _save("reference", tmp_path_factory.mktemp("plans") / "crawl")


def test_three_arm_plan_tracks_with_the_same_command(tmp_path):
    plan_dir = _save("three_arm", tmp_path / "crawl3")
    out = tmp_path / "out3"
    assert main(["track", str(plan_dir), "--controller", "diffik", "--no-plots", "--out", str(out)]) == 0
    summary = json.loads((out / "tracking.json").read_text())
    arms = load_robot("three_arm").arm_names
    assert len(arms) == 3 and set(summary["mean_error_m"]) == {"base", *arms}
    assert not summary["body_collision"] and summary["dock_breakaways"] == 0


@pytest.mark.slow
def test_track_writes_json_npz_and_figures(plan_dir, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["track", str(plan_dir), "--controller", "impedance", "--out", str(out)]) == 0
    summary = json.loads((out / "tracking.json").read_text())
    assert set(summary) == ISSUE_KEYS
    assert summary["controller"] == "impedance" and summary["plan"] == "crawl"
    assert set(summary["mean_error_m"]) == set(summary["max_error_m"]) == {"base", "LF", "LH", "RF", "RH"}
    assert summary["sim_time_s"] == pytest.approx(3.0)
    z = np.load(out / "tracking.npz")
    assert z["planned_base_pos"].shape == z["achieved_base_pos"].shape == (151, 3)  # 3 s at 50 Hz
    assert z["planned_ee_pos"].shape == z["achieved_ee_pos"].shape == (151, 4, 3)
    d = np.linalg.norm(z["achieved_base_pos"] - z["planned_base_pos"], axis=-1)
    assert summary["mean_error_m"]["base"] == pytest.approx(d.mean())
    assert summary["final_base_error_m"] == pytest.approx(d[-1])
    for f in ("tracking_base.png", "tracking_ee.png"):
        assert (out / f).stat().st_size > 10_000
    assert "mean error" in capsys.readouterr().out


@pytest.mark.slow
def test_track_randomized_seeded(plan_dir, tmp_path):
    outs = []
    for seed in (5, 5):
        out = tmp_path / f"r{len(outs)}"
        assert main(["track", str(plan_dir), "--controller", "diffik", "--seed", str(seed), "--randomize",
                     "--no-plots", "--out", str(out)]) == 0
        outs.append(json.loads((out / "tracking.json").read_text()))
    assert outs[0]["mean_error_m"] == outs[1]["mean_error_m"]


@pytest.mark.parametrize("argv, message", [
    (["track", "{missing}", "--controller", "diffik"], "plan directory not found"),
    (["track", "{plan}", "--controller", "nosuch"], "unknown controller 'nosuch'"),
    (["track", "{empty}", "--controller", "diffik"], "no plan at"),
    (["track", "{plan}", "--controller", "diffik", "--policy", "p.pt"], "--policy applies to --controller rl"),
    (["track", "{plan}", "--replan", "0"], "--replan must be a rate in (0, 10] Hz"),
    (["track", "{plan}", "--replan", "nan"], "--replan must be a rate"),
    (["faults", "{plan}", "--replan", "50"], "--replan must be a rate"),
    (["track", "{plan}", "--replan-always"], "--replan-always needs --replan HZ"),
    (["track", "{plan}", "--replan-latency", "0.3"], "--replan-latency needs --replan HZ"),
    (["faults", "{plan}", "--replan", "2", "--replan-latency", "-1"], "--replan-latency needs --replan HZ and a number of seconds >= 0"),
])
def test_track_bad_input_is_one_line_error(plan_dir, tmp_path, capsys, argv, message):
    empty = tmp_path / "empty"
    empty.mkdir()
    subs = {"{missing}": str(tmp_path / "nope"), "{plan}": str(plan_dir), "{empty}": str(empty)}
    argv = [subs.get(a, a) for a in argv] + ["--out", str(tmp_path / "o")]
    assert main(argv) == 1
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()  # refused before anything is written


def test_track_requires_out(plan_dir):
    with pytest.raises(SystemExit) as e:
        main(["track", str(plan_dir)])
    assert e.value.code != 0


def test_cli_help_and_reproduce_read_the_registry(capsys):
    """The controller names in track's help and reproduce's defaults, and the faults in faults'
    help, come from their one registry;
    building the CLI imports neither torch nor MuJoCo."""
    import subprocess
    import sys

    from spacecrawl.evaluate.controllers import CONTROLLERS, default_controllers

    with pytest.raises(SystemExit):
        main(["track", "--help"])
    out = capsys.readouterr().out
    assert all(name in out for name in CONTROLLERS)
    assert default_controllers()[:2] == ["diffik", "impedance"] and set(default_controllers()) <= set(CONTROLLERS)
    from spacecrawl.evaluate.faults import FAULTS

    with pytest.raises(SystemExit):
        main(["faults", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert all(f"{name}: {cls.description}" in out for name, cls in FAULTS.items())
    code = "import sys; from spacecrawl.cli import build_parser; build_parser(); print('torch' in sys.modules, 'mujoco' in sys.modules)"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.stdout.split() == ["False", "False"], r.stdout + r.stderr
