"""Thrusters off (the paper's previous work) versus on, same small problem: without thrusters the
arms alone must accelerate and steady the body, so contact forces peak much higher and the body
accelerates, rotates and oscillates more (paper Figs. 5-7)."""

from __future__ import annotations

import pytest

import numpy as np
from test_planner_common import solved

from spacecrawl.planner.checker import check_plan
from spacecrawl.planner.formulation import robot_model


@pytest.mark.slow
def test_thrusters_off_needs_larger_forces_and_accelerations():
    on, off = solved(True), solved(False)
    assert on.status == off.status == "solved"
    s_on, s_off = on.plan.summary, off.plan.summary
    assert s_off["peak_contact_force_N"] > 5 * s_on["peak_contact_force_N"]
    assert s_off["rms_base_acc"] > 1.1 * s_on["rms_base_acc"]
    assert s_off["rms_base_acc_xyz"][2] > 3 * s_on["rms_base_acc_xyz"][2]  # vertical oscillation
    assert s_off["rms_base_angular_acc"] > 1.5 * s_on["rms_base_angular_acc"]
    assert max(s_off["max_abs_base_euler_deg"]) > 2 * max(s_on["max_abs_base_euler_deg"])
    assert s_off["rms_base_jerk_xyz"][2] > 2 * s_on["rms_base_jerk_xyz"][2]  # a less smooth motion
    # thrusters really off, and the off plan is physically consistent too
    assert np.all(off.plan.thrusters == 0.0)
    assert check_plan(off.plan, robot_model("reference")).passed
