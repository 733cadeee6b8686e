"""The executor on a Ray cluster (a real one, started here on this machine): results in order with
their progress calls and errors as on local workers, reproduce's commands with their logs; a plan
library built through it equals the local build; a worker killed mid-solve has its task retried,
and no plan is lost."""

from __future__ import annotations

import json
import os
import re
import signal
import threading
import time
from pathlib import Path

import pytest

import spacecrawl
from spacecrawl.executor import run_tasks
from spacecrawl.learn.config import LibraryConfig
from spacecrawl.learn.plan_library import build_library

ray = pytest.importorskip("ray", reason="the cluster extra is not installed (pip install 'spacecrawl[cluster]')")

from test_executor import _fail_on, _square_and_pid  # noqa: E402  the same tasks as the local executor's tests

pytestmark = pytest.mark.slow

# four short docked crawls of one structure: each worker builds it once (about 20 s on 2 cores)
# and then solves a plan in about 8 s
SPEC = LibraryConfig(n_plans=4, seed=5, approach_share=0.0, distance=(0.4, 0.5), durations=(12.0,))
NAMES = ["plan_000", "plan_001", "plan_002", "plan_003"]


@pytest.fixture(scope="module")
def ray_cluster():
    """A private two-CPU Ray cluster on this machine, whatever else runs here; its workers import
    spacecrawl and this module from where the tests do."""
    old = os.environ.get("PYTHONPATH")
    paths = [str(Path(spacecrawl.__file__).parents[1]), str(Path(__file__).parent)]
    os.environ["PYTHONPATH"] = os.pathsep.join(paths + ([old] if old else []))
    # Ray runs its workers at nice 15, where the other test worker on this machine starves them
    nice = os.environ.setdefault("RAY_worker_niceness", "0") if "RAY_worker_niceness" not in os.environ else None
    try:
        ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="WARNING", log_to_driver=False)
        yield
    finally:
        ray.shutdown()
        if nice is not None:
            os.environ.pop("RAY_worker_niceness")
        if old is None:
            os.environ.pop("PYTHONPATH", None)
        else:
            os.environ["PYTHONPATH"] = old


@pytest.fixture(scope="module")
def local_costs(tmp_path_factory) -> dict[str, float]:
    dirs = build_library(tmp_path_factory.mktemp("local"), SPEC, log=lambda s: None, jobs=2)
    return _costs(dirs)


def _costs(dirs: list[Path]) -> dict[str, float]:
    return {d.name: json.loads((d / "plan.json").read_text())["cost"] for d in dirs}


def _assert_same_plans(dirs: list[Path], local: dict[str, float]) -> None:
    assert [d.name for d in dirs] == NAMES == list(local)
    assert all((d / "plan.npz").is_file() for d in dirs)
    ray_costs = _costs(dirs)
    for name in NAMES:
        assert ray_costs[name] == pytest.approx(local[name], rel=1e-6), name


def test_results_in_order_with_progress_and_errors(ray_cluster):
    seen = []
    out = list(run_tasks(_square_and_pid, [(i,) for i in range(5)], cluster="ray",
                         on_done=lambda i, r, t: seen.append(i)))
    assert [r for r, _ in out] == [0, 1, 4, 9, 16] and seen == [0, 1, 2, 3, 4]
    assert os.getpid() not in {pid for _, pid in out}
    with pytest.raises(ValueError, match="task 2 failed"):  # the task's own error, not Ray's wrapper
        list(run_tasks(_fail_on, [(i,) for i in range(4)], cluster="ray"))


def test_reproduce_commands_on_ray_keep_their_logs_and_failures(ray_cluster, tmp_path):
    from spacecrawl.errors import SpacecrawlError
    from spacecrawl.reproduce import _run_all

    todo = [["robot", "show"], ["check", str(tmp_path / "no-such-plan")]]
    with pytest.raises(SpacecrawlError, match=r"1 of 2 commands failed: 'spacecrawl check .*no-such-plan'"):
        _run_all(todo, 1, tmp_path / "logs", cluster="ray")
    logs = {p.name: p.read_text() for p in (tmp_path / "logs").glob("*.log")}
    assert "LF" in logs["robot_show.log"] and "error" in logs["check_no-such-plan.log"]
    from spacecrawl.executor import run_cli_logged  # the same command in this process writes the same output

    assert run_cli_logged(["robot", "show"], tmp_path / "here.log") == 0
    assert (tmp_path / "here.log").read_text() == logs["robot_show.log"]


def test_a_library_built_on_ray_equals_the_local_build(ray_cluster, local_costs, tmp_path, capfd):
    dirs = build_library(tmp_path, SPEC, log=print, cluster="ray")
    _assert_same_plans(dirs, local_costs)
    solved = re.findall(r"plan library: (plan_\d+) solved", capfd.readouterr().out)
    assert solved == NAMES  # one progress line per plan, in order
    assert not list(tmp_path.rglob("*.part"))


def _solving_workers() -> list[int]:
    """The pids of Ray workers running a plan library task now (Ray titles them ray::solve_one)."""
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if (d / "cmdline").read_bytes().startswith(b"ray::solve_one"):
                    pids.append(int(d.name))
            except OSError:  # gone meanwhile
                pass
    return pids


def test_a_worker_killed_mid_solve_is_retried_and_no_plan_is_lost(ray_cluster, local_costs, tmp_path):
    result: dict = {}

    def build() -> None:
        try:
            result["dirs"] = build_library(tmp_path, SPEC, log=lambda s: None, cluster="ray")
        except BaseException as e:  # noqa: BLE001  reported by the assertion below
            result["error"] = e

    builder = threading.Thread(target=build)
    builder.start()
    killed = None
    deadline = time.monotonic() + 60
    while killed is None and builder.is_alive() and time.monotonic() < deadline:
        pids = _solving_workers()
        if pids:
            time.sleep(1.0)  # well into its solve
            killed = pids[0]
            os.kill(killed, signal.SIGKILL)
        time.sleep(0.1)
    builder.join(timeout=240)
    assert killed is not None, "no ray::solve_one worker was seen"
    assert "error" not in result, result.get("error")
    _assert_same_plans(result["dirs"], local_costs)  # all four, the killed one's solved again


def test_validate_batches_on_ray_equal_the_local_ones(ray_cluster):
    """validate's task (one batch of tracking runs of a controller) gives the same errors on a Ray
    worker as in this process (impedance, its reference, on a short plan)."""
    from spacecrawl.evaluate.validate import _track

    plan = Path(__file__).resolve().parents[1] / "data" / "crawl-8s"
    tasks = [([plan], "impedance", None)]
    local = list(run_tasks(_track, tasks))
    on_ray = list(run_tasks(_track, tasks, cluster="ray"))
    # equal but for the last bits of torch's threaded sums (a Ray worker runs on one thread)
    assert on_ray[0][0] == pytest.approx(local[0][0], rel=1e-6)
    assert local[0][0]["base"] > 0
