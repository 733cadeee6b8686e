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
import functools
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from spacecrawl.config import load_toml, resolve_config
from spacecrawl.errors import SpacecrawlError
from spacecrawl.plan.track import TrackPlan, load_track_plan
from spacecrawl.learn.config import LibraryConfig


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


def build_library(out_dir: str | Path, spec: LibraryConfig, log=print, jobs: int = 1) -> list[Path]:
    """Solve every library scenario that is not cached in `out_dir` yet; returns the plan dirs.
    jobs > 1 solves plans in that many processes at once (forked workers, one core each): each
    worker claims the next unsolved plan, so long and short plans balance across them."""
    from spacecrawl import background

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "spec.json").write_text(json.dumps(dataclasses.asdict(spec), indent=1))
    drawn = draw_scenarios(spec)
    todo = [(name, data) for name, data in drawn if not (out / name / "plan.npz").is_file()]
    if todo:
        t0 = time.perf_counter()
        claims = Path(tempfile.mkdtemp(prefix=".claims-", dir=out))  # this build's only: a crashed build's claims die with it
        try:
            workers = [background.start(functools.partial(_solve_claimed, out, claims, todo, len(drawn), t0, log))
                       for _ in range(max(1, min(jobs, len(todo))) - 1)]
            _solve_claimed(out, claims, todo, len(drawn), t0, log)
            if any(code != 0 for code in background.wait(workers)):
                log("plan library: a worker stopped early; run the command again to solve the plans it left")
        finally:
            shutil.rmtree(claims, ignore_errors=True)
    dirs = [out / name for name, _ in drawn if (out / name / "plan.npz").is_file()]
    if not dirs:
        raise SpacecrawlError(f"plan library in {out} is empty: no scenario solved")
    return dirs


def _solve_claimed(out: Path, claims: Path, todo: list[tuple[str, dict]], n_drawn: int, t0: float, log) -> None:
    """Solve, one after another, the plans of `todo` that no other worker has claimed yet."""
    from spacecrawl.plan.file import save_plan
    from spacecrawl.planner.scenario import parse_scenario
    from spacecrawl.planner.solve import solve

    for name, data in todo:
        try:  # an exclusive create: exactly one worker gets each plan
            os.close(os.open(claims / name, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            continue
        r = solve(parse_scenario(data, source=f"library {name}", name=name))
        if not r.success:
            log(f"plan library: {name} failed ({r.status}); skipped")
            sys.stdout.flush()
            continue
        save_plan(r.plan, out / name)
        done = sum((out / n / "plan.npz").is_file() for n, _ in todo)
        el = time.perf_counter() - t0
        log(f"plan library: {name} solved in {r.solve_s:.1f} s, {done}/{len(todo)} new of {n_drawn} "
            f"(elapsed {el:.0f} s, ETA {el / done * (len(todo) - done):.0f} s)")
        sys.stdout.flush()  # a forked worker leaves by os._exit, which flushes nothing


def load_library(dirs: list[Path]) -> list[TrackPlan]:
    """The library's plans, each subsampled to its robot's control rate."""
    plans = [load_track_plan(d) for d in dirs]
    return [p.subsampled(p.robot.policy_hz) for p in plans]


def main(argv: list[str] | None = None) -> int:
    """python -m spacecrawl.learn.plan_library DIR [--config cpu] [--plans N] [--seed S]: solve a
    library, e.g. a held-out one (another seed) to pick checkpoints on plans the policy never saw."""
    import argparse

    from spacecrawl.learn.config import load_train_config

    ap = argparse.ArgumentParser(description="solve a plan library (the training config's [env.library])")
    ap.add_argument("dir")
    ap.add_argument("--config", default="cpu")
    ap.add_argument("--plans", type=int, default=None)
    ap.add_argument("--seed", type=int, default=None, help="other than the config's: a held-out library")
    ap.add_argument("--jobs", type=int, default=1, help="plans solved at once, one process (core) each")
    a = ap.parse_args(argv)
    try:
        spec = load_train_config(a.config).env.library
        spec = dataclasses.replace(spec, n_plans=a.plans if a.plans is not None else spec.n_plans,
                                   seed=a.seed if a.seed is not None else spec.seed)
        if a.jobs < 1:
            raise SpacecrawlError(f"--jobs must be at least 1, got {a.jobs}")
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one core per worker (as `spacecrawl plan` sets)
        build_library(a.dir, spec, jobs=a.jobs)
    except SpacecrawlError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
