"""A plan's figures: the six of one plan, drawn in the calling process."""

from __future__ import annotations

import os

from spacecrawl.plan.file import load_plan
from spacecrawl.planner import plots

FIGURES = ["body_pose.png", "thrust.png", "body_acceleration.png", "ee_positions.png", "ee_forces.png", "gait.png"]


def test_a_plan_has_its_six_figures(tmp_path):
    plan = load_plan(os.path.join(os.path.dirname(os.path.dirname(__file__)), "data", "case1-x"))
    files = plots.plan_figures({"plan": plan}, tmp_path)
    assert [p.name for p in files] == FIGURES
    assert all(p.stat().st_size > 5000 for p in files)
