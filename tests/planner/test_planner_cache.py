"""The solver set-up is paid once per structure: kept in memory within a process and on disk across
processes (planner/solver_cache.py); a new start or goal reuses both; a corrupt entry is rebuilt."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_planner_common import small_scenario

from spacecrawl.planner import memory
from spacecrawl.planner import solve as solve_mod
from spacecrawl.planner import solver_cache


@pytest.fixture()
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(solver_cache.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(solve_mod, "_CACHE", {})  # a fresh process, as far as the solver is concerned
    monkeypatch.setattr(memory, "memory_dirs", lambda: [])  # the derivative cache alone, every solve cold
    return tmp_path / "solvers"


def _entries(cache):
    solver_cache.wait()  # entries are written by a child process beside the solve
    return sorted(cache.glob("*.casadi.gz"))


@pytest.mark.slow
def test_disk_cache_is_reused_across_processes(cache):
    sc = small_scenario()
    first = solve_mod.solve(sc)
    assert first.plan.summary["solver_source"] == "built"
    assert len(_entries(cache)) == 1
    solve_mod._CACHE.clear()  # what a new process sees: only the disk
    second = solve_mod.solve(sc)
    assert second.plan.summary["solver_source"] == "disk cache"
    assert second.status == "solved"
    assert np.isclose(second.cost, first.cost, rtol=1e-6)
    assert np.allclose(second.x, first.x, atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["truncate", "garbage", "flip"])
def test_corrupt_entry_is_rebuilt(cache, damage):
    sc = small_scenario()
    ref = solve_mod.solve(sc)
    (path,) = _entries(cache)
    raw = path.read_bytes()
    if damage == "truncate":
        path.write_bytes(raw[: len(raw) // 2])
    elif damage == "garbage":
        path.write_bytes(b"not a cache entry")
    else:  # a valid gzip stream whose payload no longer matches its checksum
        import gzip
        text = gzip.decompress(raw).decode()
        head, body = text.split("\n", 1)
        body = ("a" if body[0] != "a" else "b") + body[1:]
        path.write_bytes(gzip.compress((head + "\n" + body).encode()))
    solve_mod._CACHE.clear()
    r = solve_mod.solve(sc)
    assert r.plan.summary["solver_source"] == "built"  # never trusted, rebuilt
    assert np.isclose(r.cost, ref.cost, rtol=1e-6)
    solve_mod._CACHE.clear()
    assert solve_mod.solve(sc).plan.summary["solver_source"] == "disk cache"  # and rewritten whole


@pytest.mark.slow
def test_goal_change_does_not_rebuild(cache, monkeypatch):
    sc = small_scenario()
    solve_mod.solve(sc)
    built = []
    real_build = solve_mod.build
    monkeypatch.setattr(solve_mod, "build", lambda s, *a, **k: built.append(k) or real_build(s, *a, **k))
    moved = dataclasses.replace(sc, goal_pos=(0.12, 0.03, 0.65), goal_euler=(0.0, 0.0, 0.05))
    r = solve_mod.solve(moved)
    assert r.status == "solved"
    assert r.plan.summary["solver_source"] == "memory"
    assert built and all(k.get("layout_only") for k in built)  # numbers only, no symbolic problem
    assert r.setup_s == 0.0
    assert np.allclose(r.plan.base_pos[-1], [0.12, 0.03, 0.65], atol=1e-6)
    # the same plan as solving the moved goal from scratch
    solve_mod._CACHE.clear()
    monkeypatch.setenv(solver_cache.CACHE_ENV, "off")
    fresh = solve_mod.solve(moved)
    assert np.isclose(r.cost, fresh.cost, rtol=1e-5)


def test_cache_off_writes_nothing(tmp_path, monkeypatch):
    monkeypatch.setenv(solver_cache.CACHE_ENV, "off")
    assert solver_cache.cache_dir() is None
    assert solver_cache.store("k", {"f": None}) is None
    assert solver_cache.load("k") is None


def test_cache_is_off_by_default(monkeypatch):
    monkeypatch.delenv(solver_cache.CACHE_ENV, raising=False)
    assert solver_cache.cache_dir() is None


@pytest.mark.parametrize("fork", [True, False])
def test_background_store_is_loadable(cache, monkeypatch, fork):
    """An entry written by the child process (or, without fork, in the caller) is whole when this
    process loads it: load waits for the child that is writing it."""
    import casadi as ca

    from spacecrawl import background
    if not fork:
        monkeypatch.setattr(background, "can_fork", lambda: False)
    x = ca.SX.sym("x", 2)
    fns = {"f": ca.Function("f", [x], [ca.sin(x[0]) * x[1]])}
    solver_cache.store_in_background("bg", fns)
    assert ("bg" in solver_cache._writing) == fork
    got = solver_cache.load("bg")
    assert got is not None and "bg" not in solver_cache._writing
    assert float(got["f"]([0.5, 2.0])) == pytest.approx(np.sin(0.5) * 2.0)


def test_key_follows_robot_numbers():
    from spacecrawl.planner.formulation import robot_model
    m = robot_model("reference")
    heavier = dataclasses.replace(m, mass=m.mass * 1.01)
    assert solver_cache.entry_key("s", m) == solver_cache.entry_key("s", m)
    assert solver_cache.entry_key("s", m) != solver_cache.entry_key("s", heavier)
    assert solver_cache.entry_key("s", m) != solver_cache.entry_key("t", m)


@pytest.mark.slow
def test_a_start_in_motion_is_a_new_bound_not_a_new_structure(cache):
    """A replan starts where the robot is, moving: the start velocity is a bound on the first node,
    on the same compiled structure, and the plan leaves with that velocity."""
    sc = small_scenario()
    solve_mod.solve(sc)
    moving = dataclasses.replace(sc, start_vel=(0.01, 0.0, 0.0), start_euler_rate=(0.0, 0.0, 0.005))
    r = solve_mod.solve(moving)
    assert r.status == "solved" and r.plan.summary["solver_source"] == "memory"
    assert np.allclose(r.plan.base_vel[0], [0.01, 0.0, 0.0], atol=1e-9)
    d = np.gradient(r.plan.base_euler[:, 2], r.plan.t)
    assert abs(d[0] - 0.005) < 5e-4  # the yaw rate at t = 0 (finite difference of the samples)
