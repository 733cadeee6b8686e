"""Robot descriptions: built-in configs load; bad configs fail with one line naming the field."""

import re

import pytest

from spacecrawl.cli import main
from spacecrawl.errors import ConfigError
from spacecrawl.robot import load_robot
from spacecrawl.robot.centroidal import centroidal_model
from spacecrawl import config_dir

REF = (config_dir() / "robots" / "reference.toml").read_text()


def write(tmp_path, text):
    p = tmp_path / "robot.toml"
    p.write_text(text)
    return p


def test_reference_robot_matches_the_paper(robot):
    assert robot.arm_names == ("LF", "LH", "RF", "RH")
    assert robot.n_joints == 6 and robot.action_size == 27
    assert robot.arm_mass == pytest.approx(20.994)  # Appendix A.1 link masses
    assert robot.total_mass == 250.0


def test_nominal_stance_puts_the_end_effectors_on_the_surface(robot):
    c = centroidal_model(robot)
    assert c.mass == pytest.approx(250.0)
    assert abs(c.nominal_ee[:, 2] + robot.initial_height).max() < 1e-3
    assert (abs(c.nominal_ee[:, :2]) > 0.5).all()  # feet spread beyond the body


@pytest.mark.parametrize("edit, field", [
    (lambda s: s.replace('total_mass = 250.0\n', ''), "total_mass"),
    (lambda s: s.replace('mass = 8.393', 'mass = -8.393'), "arm.links[2].mass"),
    (lambda s: s.replace('[body]\n', '[body]\ncolour = "red"\n'), "body.colour"),
    (lambda s: s.replace('max_force = [20.0, 20.0, 20.0, 20.0, 40.0, 20.0]', 'max_force = [20.0, 20.0]'),
     "thrusters.max_force"),
    (lambda s: s.replace('stiffness = 100.0', 'stiffness = "stiff"'), "arm.pd.stiffness"),
])
def test_bad_config_names_the_field(tmp_path, edit, field):
    p = write(tmp_path, edit(REF))
    with pytest.raises(ConfigError, match=re.escape(f"'{field}'")):
        load_robot(p)


def test_cli_reports_bad_config_in_one_line(tmp_path, capsys):
    p = write(tmp_path, REF.replace("mass = 8.393", "mass = -1.0"))
    assert main(["robot", "show", "--config", str(p)]) == 1
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "arm.links[2].mass" in err and "Traceback" not in err


def test_cli_reports_malformed_toml_and_missing_file(tmp_path, capsys):
    assert main(["robot", "show", "--config", str(write(tmp_path, "name = [unclosed"))]) == 1
    assert "malformed TOML" in capsys.readouterr().err
    assert main(["robot", "show", "--config", str(tmp_path / "nope.toml")]) == 1
    assert "not found" in capsys.readouterr().err


def test_robot_show_prints_the_description(capsys):
    assert main(["robot", "show"]) == 0
    out = capsys.readouterr().out
    for word in ("LF", "RH", "shoulder_pan", "wrist_3", "250.000 kg", "thrusters"):
        assert word in out


def test_robot_show_png_writes_a_picture_or_explains(tmp_path, capsys):
    png = tmp_path / "robot.png"
    rc = main(["robot", "show", "--png", str(png)])
    if rc == 0:
        assert png.stat().st_size > 10_000
    else:  # no GL on this machine: a clear one-line message, no traceback
        assert "renderer" in capsys.readouterr().err


@pytest.mark.parametrize("name", ["reference", "three_arm"])
def test_every_corner_of_the_kinematic_box_is_reachable_face_down(name):
    """The planner may put an EE anywhere in its box: the arm must reach it with the docking face
    in its nominal (down) orientation, or plans ask for contacts the robot cannot make."""
    import itertools

    import numpy as np

    from spacecrawl.robot.kinematics import ArmKinematics, IKWeights
    from spacecrawl.robot.model_builder import build_model

    desc = load_robot(name)
    kin = ArmKinematics(build_model(desc), desc)
    q0 = kin.q_nominal[None]
    p0, R0 = kin.forward(q0)[:2]
    box = kin.tensor(np.array([m.box_half_size for m in desc.mounts]))
    exact = IKWeights(posture=0.0, damping=0.01, max_step=0.1)
    # every corner of every arm's box at once: one batch of 27 robots
    signs = kin.tensor(np.array(list(itertools.product([-1, 0, 1], repeat=3))))  # (27, 3)
    target = p0 + signs[:, None, :] * box
    q, _ = kin.solve(q0.expand(len(signs), -1, -1), target, R0.expand(len(signs), -1, -1, -1), iterations=300,
                     weights=exact, tol=1e-8)
    p, R = kin.forward(q)[:2]
    assert (R[..., :, 2] - R0[..., :, 2]).abs().max() < 1e-2  # face still down
    assert np.linalg.norm((p - target).numpy(), axis=-1).max() < 2e-3


def test_a_closed_output_pipe_ends_the_command_quietly():
    """`spacecrawl robot show | head -1`: the reader closes the pipe early; no traceback, exit 141."""
    import subprocess
    import sys

    p = subprocess.Popen([sys.executable, "-m", "spacecrawl", "robot", "show"], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE)
    p.stdout.close()  # the reader is gone before the first line
    err = p.stderr.read().decode()
    assert p.wait() == 141 and "Traceback" not in err and err == ""
