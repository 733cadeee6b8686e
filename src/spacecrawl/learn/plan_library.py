"""A library of planner trajectories to train the tracking policy on.

The paper trained on synthetic targets because its planner took ~10 s per plan; ours solves a
case in seconds, so the policy trains on what it will track in deployment: whole-body plans with
their contact forces, thrust and gait. The library is drawn from a scenario family, not from the
evaluation cases: each plan takes a base scenario (docked crawl or free approach) and draws a
goal direction, distance and duration (`LibraryConfig`). Plans are solved once and cached in a
directory (`DIR/plan_NNN/plan.npz`), so training runs and resumes reuse them.

Windows: an episode tracks `episode_s` seconds of a plan starting at a random sample (see
`learn/env.py`), so every phase of the gait (lead-in, swings, touch-downs, approach) is seen.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import sys
from pathlib import Path

import numpy as np

from spacecrawl.config import load_toml, resolve_config
from spacecrawl.errors import SpacecrawlError
from spacecrawl.learn.config import LibraryConfig
from spacecrawl.paths import write_atomic
from spacecrawl.plan.track import TrackPlan, load_track_plan


def draw_scenarios(spec: LibraryConfig) -> list[tuple[str, dict]]:
    """(name, scenario TOML dict) for each library plan, from the spec's seed."""
    rng = np.random.default_rng(spec.seed)
    out = []
    for k in range(spec.n_plans):
        free = rng.uniform() < spec.approach_share
        base = load_toml(resolve_config(spec.approach_scenario if free else spec.crawl_scenario, "scenarios"), "scenarios")
        data = copy.deepcopy(base)
        ang = rng.uniform(-np.pi, np.pi)
        dist = rng.uniform(*spec.distance)
        duration = float(rng.choice(spec.durations))
        start = np.asarray(data["start"]["base_pos"], float)
        goal = np.asarray(data["goal"]["base_pos"], float).copy()
        goal[0], goal[1] = start[0] + dist * np.cos(ang), start[1] + dist * np.sin(ang)
        data["goal"]["base_pos"] = [float(g) for g in goal]
        e = list(data["goal"].get("base_euler", [0.0, 0.0, 0.0]))
        e[2] = float(np.deg2rad(rng.uniform(-spec.yaw_deg, spec.yaw_deg)))
        data["goal"]["base_euler"] = e
        # the free-start template's duration also covers its approach swing
        extra = float(data["gait"].get("approach", 0.0)) if free else 0.0
        data["duration"] = duration + extra
        data.setdefault("solver", {})["print_level"] = 0
        out.append((f"plan_{k:03d}", data))
    return out


def build_library(out_dir: str | Path, spec: LibraryConfig, log=print, jobs: int = 1,
                  cluster: str | None = None) -> list[Path]:
    """Solve every library scenario that is not cached in `out_dir` yet; returns the plan dirs.
    jobs > 1 solves plans in that many processes at once, or `cluster` on a Ray cluster
    (spacecrawl/executor.py), one plan a task, so long and short plans balance across them."""
    from spacecrawl.executor import run_tasks

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "spec.json", json.dumps(dataclasses.asdict(spec), indent=1))
    drawn = draw_scenarios(spec)
    todo = [(name, data) for name, data in drawn if not (out / name / "plan.npz").is_file()]
    done = 0

    def report(i: int, result: tuple[str, bool, str, float], elapsed: float) -> None:
        nonlocal done
        name, ok, status, solve_s = result
        if not ok:
            log(f"plan library: {name} failed ({status}); skipped")
            return
        done += 1
        log(f"plan library: {name} solved in {solve_s:.1f} s, {done}/{len(todo)} new of {len(drawn)} "
            f"(elapsed {elapsed:.0f} s, ETA {elapsed / (i + 1) * (len(todo) - i - 1):.0f} s)")

    tasks = [(out.resolve(), name, data) for name, data in todo]  # absolute: a cluster worker's cwd is not ours
    for _ in run_tasks(solve_one, tasks, jobs, on_done=report, cluster=cluster):
        pass
    dirs = [out / name for name, _ in drawn if (out / name / "plan.npz").is_file()]
    if not dirs:
        raise SpacecrawlError(f"plan library in {out} is empty: no scenario solved")
    return dirs


def solve_one(out: Path, name: str, data: dict) -> tuple[str, bool, str, float]:
    """Solve one library scenario and save its plan in out/name: (name, success, status, solve s).
    save_plan writes plan.npz last and atomically: a worker killed mid-task leaves no plan there,
    and its retry (or the next build) solves it again."""
    from spacecrawl.plan.file import save_plan
    from spacecrawl.planner.scenario import parse_scenario
    from spacecrawl.planner.solve import solve

    r = solve(parse_scenario(data, source=f"library {name}", name=name))
    if r.success:
        save_plan(r.plan, Path(out) / name)
    return name, bool(r.success), str(r.status), float(r.solve_s)


def load_library(dirs: list[Path]) -> list[TrackPlan]:
    """The library's plans, each subsampled to its robot's control rate."""
    plans = [load_track_plan(d) for d in dirs]
    return [p.subsampled(p.robot.policy_hz) for p in plans]


def main(argv: list[str] | None = None) -> int:
    """python -m spacecrawl.learn.plan_library DIR [--config cpu] [--plans N] [--seed S] [--jobs J]
    [--cluster ray]: solve a library, e.g. a held-out one (another seed) to pick checkpoints on
    plans the policy never saw."""
    import argparse

    from spacecrawl.executor import add_cluster_option, cli_cluster
    from spacecrawl.learn.config import load_train_config

    ap = argparse.ArgumentParser(description="solve a plan library (the training config's [env.library])")
    ap.add_argument("dir")
    ap.add_argument("--config", default="cpu")
    ap.add_argument("--plans", type=int, default=None)
    ap.add_argument("--seed", type=int, default=None, help="other than the config's: a held-out library")
    ap.add_argument("--jobs", type=int, default=1, help="plans solved at once, one process (core) each")
    add_cluster_option(ap)
    a = ap.parse_args(argv)
    try:
        cluster = cli_cluster(a.cluster)
        spec = load_train_config(a.config).env.library
        spec = dataclasses.replace(spec, n_plans=a.plans if a.plans is not None else spec.n_plans,
                                   seed=a.seed if a.seed is not None else spec.seed)
        if a.jobs < 1:
            raise SpacecrawlError(f"--jobs must be at least 1, got {a.jobs}")
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core per worker (as `spacecrawl plan` sets)
        build_library(a.dir, spec, jobs=a.jobs, cluster=cluster)
    except SpacecrawlError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
