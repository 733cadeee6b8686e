"""The solver set-up is paid once per structure: kept within a process, and across processes as a
compiled library of the structure's functions (planner/compiled.py) that a fresh process loads
instead of building the symbolic problem; a new start or goal reuses both; a corrupt or
mismatched library is ignored with one line."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_planner_common import small_scenario

from spacecrawl.planner import compiled, memory
from spacecrawl.planner import solve as solve_mod


def tiny_scenario():
    """The smallest structure the planner makes (a short two-contact crawl): it compiles in about a minute."""
    return small_scenario(dx=0.05, T=6.0)


@pytest.fixture()
def fresh(tmp_path, monkeypatch):
    """A new process as far as the solver is concerned, with its user cache in tmp_path, cold solves."""
    monkeypatch.setenv(compiled.CACHE_ENV, str(tmp_path))
    monkeypatch.setattr(solve_mod, "_CACHE", {})
    monkeypatch.setattr(memory, "memory_dirs", lambda: [])
    monkeypatch.setattr(compiled, "build_in_background", lambda key, sc: False)  # libraries written by the tests
    return tmp_path


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    """The tiny structure's library, written once; (cache root, its key, the symbolic solve)."""
    root = tmp_path_factory.mktemp("cache")
    mp = pytest.MonkeyPatch()
    mp.setenv(compiled.CACHE_ENV, str(root))
    mp.setenv("CC", "cc")
    mp.setattr(memory, "memory_dirs", lambda: [])
    if compiled.compiler() is None:
        mp.undo()
        pytest.skip("no C compiler (cc) here")
    try:
        sc = tiny_scenario()
        comp, _ = solve_mod.compile_problem(sc, symbolic=True)
        ref = solve_mod.solve(sc)
        key = compiled.entry_key(solve_mod.structure_key(sc), solve_mod.robot_model(sc.robot))
        compiled.write(key, comp)
    finally:
        mp.undo()
    return root, key, ref


def _copy(library, tmp_path):
    import shutil
    root, key, ref = library
    shutil.copytree(root / "compiled", tmp_path / "compiled")
    return tmp_path / "compiled" / key, ref


@pytest.mark.slow
def test_a_fresh_process_solves_from_the_library_without_the_symbolic_problem(library, fresh, monkeypatch):
    _, ref = _copy(library, fresh)
    built = []
    real_build = solve_mod.build
    monkeypatch.setattr(solve_mod, "build", lambda s, *a, **k: built.append(k) or real_build(s, *a, **k))
    r = solve_mod.solve(tiny_scenario())
    assert r.plan.summary["solver_source"] == "compiled"
    assert built and all(k.get("layout_only") for k in built)  # numbers only
    assert r.status == "solved" and r.iterations == ref.iterations
    assert r.cost == pytest.approx(ref.cost, rel=1e-9)
    assert np.allclose(r.x, ref.x, atol=1e-8)
    assert r.setup_s < 0.5  # no differentiation: loading and one nlpsol


@pytest.mark.slow
def test_a_moved_goal_from_the_library_is_the_symbolic_plan(library, fresh, monkeypatch):
    _copy(library, fresh)
    moved = dataclasses.replace(tiny_scenario(), goal_pos=(0.09, 0.02, 0.65), goal_euler=(0.0, 0.0, 0.04))
    r = solve_mod.solve(moved)
    assert r.plan.summary["solver_source"] == "compiled"
    monkeypatch.setattr(solve_mod, "_CACHE", {})
    monkeypatch.setenv(compiled.CACHE_ENV, "off")
    sym = solve_mod.solve(moved)
    assert sym.plan.summary["solver_source"] == "built"
    assert r.cost == pytest.approx(sym.cost, rel=1e-9)
    assert np.allclose(r.plan.base_pos, sym.plan.base_pos, atol=1e-8)


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["library", "meta", "layout"])
def test_a_bad_library_is_ignored_with_one_line(library, fresh, capsys, damage):
    entry, ref = _copy(library, fresh)
    if damage == "library":
        (entry / compiled.LIBRARY).write_bytes(b"not a shared library")
    elif damage == "meta":
        (entry / compiled.META).write_bytes(b"garbage")
    else:  # a library of another layout under this key
        with np.load(entry / compiled.META) as z:
            d = dict(z)
        d["lifted_offset"] = d["lifted_offset"] + 1
        np.savez(entry / compiled.META, **d)
    r = solve_mod.solve(tiny_scenario())
    err = capsys.readouterr().err
    assert r.plan.summary["solver_source"] == "built" and r.cost == pytest.approx(ref.cost, rel=1e-9)
    notes = [line for line in err.splitlines() if "compiled structure" in line]
    assert len(notes) == 1 and "ignored" in notes[0]
    assert not entry.exists()  # removed, to be rebuilt


def test_background_builds_start_once_and_only_where_they_can(tmp_path, monkeypatch):
    import subprocess
    started = []
    monkeypatch.setattr(subprocess, "Popen", lambda *a, **k: started.append(a[0]))
    sc = tiny_scenario()
    monkeypatch.setenv(compiled.CACHE_ENV, "off")
    assert not compiled.build_in_background("k1", sc)
    monkeypatch.setenv(compiled.CACHE_ENV, str(tmp_path))
    monkeypatch.setenv("CC", "no-such-compiler")
    assert not compiled.build_in_background("k1", sc)
    monkeypatch.setenv("CC", "cc")
    if compiled.compiler() is None:
        pytest.skip("no C compiler here")
    assert compiled.build_in_background("k1", sc)
    assert not compiled.build_in_background("k1", sc)  # that one is being built
    assert not compiled.build_in_background("k2", sc)  # one build at a time
    assert len(started) == 1 and started[0][-2:][0] == "k1"


def test_key_follows_robot_numbers():
    m = solve_mod.robot_model("reference")
    heavier = dataclasses.replace(m, mass=m.mass * 1.01)
    assert compiled.entry_key("s", m) == compiled.entry_key("s", m)
    assert compiled.entry_key("s", m) != compiled.entry_key("s", heavier)
    assert compiled.entry_key("s", m) != compiled.entry_key("t", m)


@pytest.mark.slow
def test_goal_change_does_not_rebuild(fresh, monkeypatch):
    sc = small_scenario()
    solve_mod.solve(sc)
    built = []
    real_build = solve_mod.build
    monkeypatch.setattr(solve_mod, "build", lambda s, *a, **k: built.append(k) or real_build(s, *a, **k))
    moved = dataclasses.replace(sc, goal_pos=(0.12, 0.03, 0.65), goal_euler=(0.0, 0.0, 0.05))
    r = solve_mod.solve(moved)
    assert r.status == "solved"
    assert r.plan.summary["setup_reused"]
    assert built and all(k.get("layout_only") for k in built)  # numbers only, no symbolic problem
    assert r.setup_s == 0.0
    assert np.allclose(r.plan.base_pos[-1], [0.12, 0.03, 0.65], atol=1e-6)
    # the same plan as solving the moved goal from scratch
    solve_mod._CACHE.clear()
    fresh_r = solve_mod.solve(moved)
    assert np.isclose(r.cost, fresh_r.cost, rtol=1e-5)


@pytest.mark.slow
def test_a_start_in_motion_is_a_new_bound_not_a_new_structure(fresh):
    """A replan starts where the robot is, moving: the start velocity is a bound on the first node,
    on the same compiled structure, and the plan leaves with that velocity."""
    sc = small_scenario()
    solve_mod.solve(sc)
    moving = dataclasses.replace(sc, start_vel=(0.01, 0.0, 0.0), start_euler_rate=(0.0, 0.0, 0.005))
    r = solve_mod.solve(moving)
    assert r.status == "solved" and r.plan.summary["setup_reused"]
    assert np.allclose(r.plan.base_vel[0], [0.01, 0.0, 0.0], atol=1e-9)
    d = np.gradient(r.plan.base_euler[:, 2], r.plan.t)
    assert abs(d[0] - 0.005) < 5e-4  # the yaw rate at t = 0 (finite difference of the samples)
