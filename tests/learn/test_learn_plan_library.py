"""The plan library's build: plans solved in parallel workers, each exactly once, and reused."""

from __future__ import annotations

import pytest

import re

from spacecrawl.learn.config import LibraryConfig
from spacecrawl.learn.plan_library import build_library

# two short docked crawls: the smallest library that gives two workers one plan each
SMALL = LibraryConfig(n_plans=2, seed=5, approach_share=0.0, distance=(0.4, 0.5), durations=(12.0,))


@pytest.mark.slow
def test_two_workers_solve_each_plan_once_and_a_rebuild_reuses_them(tmp_path, capfd):
    dirs = build_library(tmp_path, SMALL, log=print, jobs=2)
    assert [d.name for d in dirs] == ["plan_000", "plan_001"]
    assert all((d / "plan.npz").is_file() and (d / "plan.json").is_file() for d in dirs)
    solved = re.findall(r"plan library: (plan_\d+) solved", capfd.readouterr().out)
    assert sorted(solved) == ["plan_000", "plan_001"]  # both workers' lines, no plan twice
    assert not list(tmp_path.rglob("*.part"))

    again = build_library(tmp_path, SMALL, log=print, jobs=2)
    assert again == dirs and "solved" not in capfd.readouterr().out


