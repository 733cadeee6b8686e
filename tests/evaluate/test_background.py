"""background.py: work in a forked child beside the parent. A plan's figures come out the same
whether half of them are drawn in a child or all in the parent, and a child that fails has its
figures drawn by the parent."""

from __future__ import annotations

import os

import pytest

from spacecrawl import background
from spacecrawl.planner import plots
from spacecrawl.plan.file import load_plan

FIGURES = ["body_pose.png", "thrust.png", "body_acceleration.png", "ee_positions.png", "ee_forces.png", "gait.png"]


@pytest.fixture(scope="module")
def plan():
    return load_plan(os.path.join(os.path.dirname(os.path.dirname(__file__)), "data", "case1-x"))


def test_start_runs_in_a_child_and_wait_reports_its_status(tmp_path):
    parent = os.getpid()
    mark = tmp_path / "pid"
    ok = background.start(lambda: mark.write_text(str(os.getpid())))
    bad = background.start(lambda: 1 / 0)
    assert background.wait([ok, bad]) == [0, 1]
    assert int(mark.read_text()) not in (0, parent)


def test_without_fork_the_job_runs_here(tmp_path, monkeypatch):
    monkeypatch.setattr(background, "can_fork", lambda: False)
    mark = tmp_path / "pid"
    assert background.start(lambda: mark.write_text(str(os.getpid()))) is None
    assert int(mark.read_text()) == os.getpid()


@pytest.mark.slow
def test_figures_are_the_same_drawn_in_two_processes_or_one(plan, tmp_path, monkeypatch):
    two = plots.plan_figures({"plan": plan}, tmp_path / "two")
    monkeypatch.setattr(background, "can_fork", lambda: False)
    one = plots.plan_figures({"plan": plan}, tmp_path / "one")
    assert [p.name for p in two] == [p.name for p in one] == FIGURES
    for a, b in zip(two, one):
        assert a.read_bytes() == b.read_bytes(), a.name


def test_a_failed_child_has_its_figures_drawn_by_the_parent(plan, tmp_path, monkeypatch):
    parent, save = os.getpid(), plots._save

    def save_in_parent_only(fig, path):
        if os.getpid() != parent:
            raise RuntimeError("the child fails")
        return save(fig, path)

    monkeypatch.setattr(plots, "_save", save_in_parent_only)
    files = plots.plan_figures({"plan": plan}, tmp_path)
    assert [p.name for p in files] == FIGURES
    assert all(p.stat().st_size > 5000 for p in files)
