"""The plan checker passes a solved plan and catches deliberately corrupted ones; plan files
round-trip; `spacecrawl check` exits non-zero on a bad plan."""

from __future__ import annotations

import numpy as np
import pytest
from test_planner_common import solved

from spacecrawl.cli import main
from spacecrawl.planner.checker import check_plan
from spacecrawl.planner.formulation import robot_model
from spacecrawl.plan.file import ARRAYS, load_plan, save_plan


@pytest.fixture(scope="module")
def plan():
    return solved(True).plan


def test_solved_plan_passes(plan):
    rep = check_plan(plan, robot_model("reference"))
    assert rep.passed, rep.text()


def test_round_trip(plan, tmp_path):
    save_plan(plan, tmp_path)
    back = load_plan(tmp_path)
    for k in ARRAYS:
        assert np.array_equal(getattr(back, k), getattr(plan, k)), k
    assert back.arm_names == plan.arm_names and back.robot == plan.robot
    assert back.summary["status"] == "solved"
    assert set(back.splines) == set(plan.splines)


def _first_contact_run(p, arm=0):
    c = p.contact[:, arm]
    i0 = int(np.argmax(c))
    i1 = i0 + int(np.argmin(c[i0:])) if not c[i0:].all() else len(c)
    return i0, i1


@pytest.mark.parametrize("what", ["slip", "dynamics", "swing_force", "thruster", "lift", "box", "dig"])
def test_corruption_is_caught(plan, what):
    p = plan.copy()
    if what == "slip":  # EE slides 5 mm while docked
        i0, i1 = _first_contact_run(p)
        p.ee_pos[(i0 + i1) // 2:i1, 0, 0] += 0.005
        name = "contact_fixed"
    elif what == "dynamics":  # an extra 5 N nobody applies
        p.base_acc[len(p.t) // 2:] += 5.0 / 250.0
        name = "dynamics_linear"
    elif what == "swing_force":
        sw = ~p.contact[:, 1]
        p.ee_force[sw, 1, 2] = 1.0
        name = "swing_force_zero"
    elif what == "thruster":
        p.thrusters[10, 1] = -1.0
        name = "thrusters"
    elif what == "lift":  # a docked EE 5 mm above the surface
        i0, i1 = _first_contact_run(p, 2)
        p.ee_pos[i0:i1, 2, 2] += 0.005
        name = "contact_on_surface"
    elif what == "dig":  # a swinging EE 1 cm into the surface
        sw = ~p.contact[:, 0]
        p.ee_pos[sw, 0, 2] = -0.01
        name = "swing_above_surface"
    else:
        p.ee_pos[:, 3, 0] += 0.3
        name = "kinematic_box"
    rep = check_plan(p, robot_model("reference"))
    assert not rep.get(name).passed, rep.text()
    assert not rep.passed


def test_check_command(plan, tmp_path, capsys):
    save_plan(plan, tmp_path / "good")
    assert main(["check", str(tmp_path / "good")]) == 0
    bad = plan.copy()
    bad.base_acc *= 3.0
    save_plan(bad, tmp_path / "bad")
    assert main(["check", str(tmp_path / "bad")]) == 1
    out = capsys.readouterr().out
    assert "FAIL dynamics_linear" in out
