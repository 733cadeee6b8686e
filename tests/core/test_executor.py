"""The one parallel executor: results in submission order from worker processes, the same as in
process; a task's error reaches the caller; bad job counts are one-line errors."""

from __future__ import annotations

import os
import sys

import pytest

from spacecrawl.errors import SpacecrawlError
from spacecrawl.executor import run_cli_logged, run_tasks


def _square_and_pid(x: int) -> tuple[int, int]:
    return x * x, os.getpid()


def _fail_on(x: int) -> int:
    if x == 2:
        raise ValueError("task 2 failed")
    return x


def test_results_in_order_from_other_processes():
    seen = []
    out = list(run_tasks(_square_and_pid, [(i,) for i in range(5)], jobs=2, on_done=lambda i, r, t: seen.append(i)))
    assert [r for r, _ in out] == [0, 1, 4, 9, 16] and seen == [0, 1, 2, 3, 4]
    assert os.getpid() not in {pid for _, pid in out}
    assert [r for r, _ in run_tasks(_square_and_pid, [(i,) for i in range(5)], jobs=1)] == [0, 1, 4, 9, 16]


def test_a_task_error_reaches_the_caller():
    with pytest.raises(ValueError, match="task 2 failed"):
        list(run_tasks(_fail_on, [(i,) for i in range(4)], jobs=2))


def test_bad_jobs_is_a_one_line_error():
    with pytest.raises(SpacecrawlError, match="--jobs must be at least 1"):
        list(run_tasks(_fail_on, [(1,)], jobs=0))


def test_cli_task_writes_its_log_and_returns_its_status(tmp_path):
    assert run_cli_logged(["robot", "show"], tmp_path / "ok.log") == 0
    assert "LF" in (tmp_path / "ok.log").read_text()
    assert run_cli_logged(["check", str(tmp_path / "missing")], tmp_path / "bad.log") == 1
    assert "error" in (tmp_path / "bad.log").read_text()


def test_ray_where_it_is_not_installed_is_one_line(monkeypatch, tmp_path, capsys):
    from spacecrawl.executor import NO_RAY, cli_cluster
    from spacecrawl.learn.plan_library import main

    monkeypatch.setitem(sys.modules, "ray", None)  # as if the cluster extra were not installed
    with pytest.raises(SpacecrawlError) as e:
        list(run_tasks(_square_and_pid, [(1,), (2,)], cluster="ray"))
    assert str(e.value) == NO_RAY == "--cluster ray needs the cluster extra: pip install 'spacecrawl[cluster]'"
    assert main([str(tmp_path / "lib"), "--plans", "1", "--cluster", "ray"]) == 1  # before any solve
    assert capsys.readouterr().err.strip() == f"error: {NO_RAY}"
    assert not (tmp_path / "lib").exists()
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    assert cli_cluster(None) == "local" and cli_cluster("local") == "local"
    monkeypatch.setenv("RAY_ADDRESS", "127.0.0.1:6379")  # selects Ray when no --cluster is given
    with pytest.raises(SpacecrawlError, match="cluster extra"):
        cli_cluster(None)
    assert cli_cluster("local") == "local"
    with pytest.raises(SpacecrawlError, match="expected local, ray or ray://HOST:PORT"):
        cli_cluster("slurm")
