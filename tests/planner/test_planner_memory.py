"""The plan memory: a solved plan is remembered; a neighbour of the same structure warm-starts from
it (and says so), to the cold solve's cost; another structure misses; a corrupt entry is ignored
with one line; a failed warm start falls back to cold; `--cold` neither reads nor writes."""

from __future__ import annotations

import dataclasses
import json

import pytest

from test_planner_common import small_scenario

from spacecrawl.planner import memory
from spacecrawl.planner import solve as solve_mod
from spacecrawl.planner.solve import solve

pytestmark = pytest.mark.slow  # every test solves


@pytest.fixture()
def memory_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("SPACECRAWL_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(memory, "SHIPPED", tmp_path / "no-shipped")  # only what the test writes
    return tmp_path / "cache" / "plan_memory"


def _neighbour(sc, dx: float = 0.05, dy: float = 0.03):
    gx, gy, gz = sc.goal_pos
    return dataclasses.replace(sc, name="neighbour", goal_pos=(gx + dx, gy + dy, gz))


def test_a_neighbour_warm_starts_from_the_remembered_plan(memory_dir):
    sc = small_scenario()
    first = solve(sc)
    assert first.success and "warm_start_from" not in first.plan.summary
    assert len(list(memory_dir.rglob("*.npz"))) == 1
    nb = _neighbour(sc)
    cold = solve(nb, memory=False)
    warm = solve(nb)
    s = warm.plan.summary
    assert warm.success and s["warm_start_from"] == "small" and s["warm_start_distance"] == pytest.approx(
        memory.distance(memory.poses_of(sc), memory.poses_of(nb)))
    assert s["stages"][0]["durations"] == "held (from memory)"
    assert warm.iterations < cold.iterations
    assert abs(warm.cost - cold.cost) <= 5e-3 * abs(cold.cost)  # within 0.5 % of the cold optimum
    assert warm.max_violation <= 1e-6
    assert len(list(memory_dir.rglob("*.npz"))) == 2  # the neighbour is remembered too


def test_another_structure_misses(memory_dir):
    solve(small_scenario())
    other = small_scenario(T=11.0)  # another duration: another NLP
    r = solve(other)
    assert "warm_start_from" not in r.plan.summary
    assert len({p.parent for p in memory_dir.rglob("*.npz")}) == 2


def test_a_corrupt_entry_is_ignored_with_one_line(memory_dir, capfd):
    sc = small_scenario()
    solve(sc)
    (entry,) = memory_dir.rglob("*.npz")
    entry.write_bytes(b"not an npz")
    r = solve(_neighbour(sc))
    err = capfd.readouterr().err
    notes = [ln for ln in err.splitlines() if "plan memory entry" in ln]
    assert len(notes) == 1 and "ignored" in notes[0] and "Traceback" not in err
    assert r.success and "warm_start_from" not in r.plan.summary


def test_a_failed_warm_start_falls_back_to_cold(memory_dir, monkeypatch, capfd):
    sc = small_scenario()
    solve(sc)
    real = solve_mod._solve_once

    def failing(sc_, warm=None, *a, mu_init=solve_mod.WARM_MU, **k):
        r = real(sc_, warm, *a, mu_init=mu_init, **k)
        if mu_init == solve_mod.MEMORY_MU:
            r.success, r.status = False, "Maximum_Iterations_Exceeded"
        return r

    monkeypatch.setattr(solve_mod, "_solve_once", failing)
    r = solve(_neighbour(sc))
    assert r.success and "warm_start_from" not in r.plan.summary
    assert "solving cold" in capfd.readouterr().err


def test_plan_cold_neither_reads_nor_writes(memory_dir, tmp_path):
    from spacecrawl.cli import main

    solve(small_scenario())
    n_before = len(list(memory_dir.rglob("*.npz")))
    scen = tmp_path / "near.toml"
    from spacecrawl.config import resolve_config

    text = resolve_config("case1-x", "scenarios").read_text()
    scen.write_text(text)
    assert main(["plan", str(scen), "--out", str(tmp_path / "p"), "--cold", "--no-plots", "--quiet"]) == 0
    summary = json.loads((tmp_path / "p" / "plan.json").read_text())
    assert "warm_start_from" not in summary and not list((tmp_path / "p").glob("*.png"))
    assert len(list(memory_dir.rglob("*.npz"))) == n_before


def test_the_shipped_memory_holds_each_builtin_scenario(monkeypatch, tmp_path):
    """A fresh install (empty user cache) finds case1-x's own solution at distance 0, of the right
    size for today's formulation (`python -m spacecrawl.planner.memory` rewrites it when not)."""
    monkeypatch.setenv("SPACECRAWL_CACHE_DIR", str(tmp_path / "empty"))
    from spacecrawl.planner.scenario import load_scenario

    sc = load_scenario("case1-x")
    digest, comp, _ = solve_mod._memory_digest(sc)
    hit = memory.nearest(digest, sc, comp.form.prob.n_x, comp.form.prob.n_g)
    assert hit is not None and hit[0].scenario == "case1-x" and hit[1] == 0.0
    assert hit[0].path.is_relative_to(memory.SHIPPED)


def test_a_remembered_solution_is_moved_to_the_new_goal():
    """retarget: the body's nodes end at the new goal and still start at the start, the footholds
    follow the body (the last one by the goal's offset), heights kept, lifted samples consistent."""
    import numpy as np

    from spacecrawl.planner.retarget import retarget

    sc = small_scenario()
    r = solve(sc, memory=False)
    nb = _neighbour(sc, dx=0.04, dy=0.03)
    comp, _ = solve_mod.compile_problem(nb)
    x = retarget(r.x, memory.poses_of(sc), comp, nb)
    prob = comp.form.prob
    P = prob.block_values(x, "base_pos.value")
    assert np.allclose(P[-1], nb.goal_pos, atol=1e-12) and np.allclose(P[0], sc.start_pos, atol=1e-12)
    for arm in comp.form.parts.arms:
        old = prob.block_values(r.x, f"ee.{arm.arm}.contact_pos")
        new = prob.block_values(x, f"ee.{arm.arm}.contact_pos")
        assert np.allclose(new[:, 2], old[:, 2])
        moved = (new[:, :2] - old[:, :2]) @ np.array([0.04, 0.03]) / 0.05 ** 2  # share of the goal's offset
        assert abs(moved[0]) < 1e-9  # the docked start's foothold stays
        assert np.all(np.diff(moved) >= -1e-9) and 0.5 < moved[-1] <= 1.0  # each later one further, with the body
    g = np.array(comp.g_fn(x)).ravel()
    for fam, first, n in prob.g_names:
        if fam == "lifted_samples":
            assert np.abs(g[first:first + n]).max() < 1e-12
