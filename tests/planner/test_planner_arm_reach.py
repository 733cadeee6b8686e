"""The least-reach constraint (planner/constraints/arm_reach.py): absent unless a mount sets
`min_reach` (the reference robot does); its rows are the squared horizontal EE distance from the
arm base; a plan solved with it keeps every EE that far out, and the checker flags a plan that
does not."""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest
from test_planner_common import family_rows, small_scenario, solved

from spacecrawl.config import load_toml, resolve_config
from spacecrawl.planner.checker import check_plan
from spacecrawl.planner.constraints import arm_reach
from spacecrawl.planner.formulation import build, robot_model
from spacecrawl.planner.solve import solve


def reach(plan, model) -> np.ndarray:
    """(K, zeta) horizontal EE distance from each arm's mount, body frame, at the plan's samples."""
    from spacecrawl.geometry import euler_to_matrix as rotation_np

    R = rotation_np(plan.base_euler)
    rel = np.einsum("kji,kaj->kai", R, plan.ee_pos - plan.base_pos[:, None])
    return np.linalg.norm((rel - model.mount_pos[None])[..., :2], axis=-1)


def robot_with_reach(tmp_path, r: float | None) -> str:
    """The reference robot's config with min_reach = r on every mount (None: no min_reach), as a file."""
    text = re.sub(r"\nmin_reach = [^\n]*", "", resolve_config("reference", "robots").read_text())
    assert text.count("\nbox_half_size = ") == 4
    path = tmp_path / f"reach_{r}.toml"
    if r is not None:
        text = text.replace("\nbox_half_size = ", f"\nmin_reach = {float(r)!r}\nbox_half_size = ")
    path.write_text(text)
    assert all(m.get("min_reach") == r for m in load_toml(path)["mounts"])
    return str(path)


def test_no_rows_without_min_reach(tmp_path):
    sc = dataclasses.replace(small_scenario(dx=0.0), robot=robot_with_reach(tmp_path, None))
    assert not any(fam == arm_reach.NAME for fam, _, _ in build(sc).prob.g_names)
    assert (robot_model(sc.robot).min_reach == 0).all()
    # the reference robot sets it on every mount
    assert any(fam == arm_reach.NAME for fam, _, _ in build(small_scenario(dx=0.0)).prob.g_names)
    assert (robot_model("reference").min_reach > 0).all()


def test_rows_are_the_squared_reach(tmp_path):
    sc = dataclasses.replace(small_scenario(dx=0.0), robot=robot_with_reach(tmp_path, 0.3))
    f = build(sc)
    x0 = f.prob.arrays()["x0"].copy()
    vals, lb, ub = family_rows(f.prob, arm_reach.NAME, x0)
    nominal = np.linalg.norm((f.parts.model.nominal_ee - f.parts.model.mount_pos)[:, :2], axis=1)
    assert len(vals) > 0 and np.allclose(lb, (0.3 + 0.005) ** 2) and np.isinf(ub).all()
    np.testing.assert_allclose(vals, np.repeat(nominal[None] ** 2, len(vals) // 4, 0).ravel(), rtol=1e-9)
    # the first knots 0.25 m along x and y: LF's EE (fixed in the world) comes 0.35 m closer to its base
    x = x0.copy()
    blk = f.prob.blocks["base_pos.value"]
    x[blk.offset:blk.offset + 3 * 2:3] += 0.25
    x[blk.offset + 1:blk.offset + 3 * 2:3] += 0.25
    vals, lb, _ = family_rows(f.prob, arm_reach.NAME, x)
    assert (vals < lb).sum() >= 2  # LF at the first two knots (at least)
    assert np.sqrt(vals.min()) == pytest.approx(nominal[0] - 0.25 * np.sqrt(2), abs=1e-6)


@pytest.mark.slow
def test_solved_plan_keeps_its_reach_and_the_checker_flags_one_that_does_not(tmp_path):
    free = solved(True).plan  # the same small problem with the reference robot's (smaller) limit
    model0 = robot_model("reference")
    r_free = reach(free, model0).min()
    limit = r_free + 0.03  # above what that plan does: the constraint must act
    sc = dataclasses.replace(small_scenario(), robot=robot_with_reach(tmp_path, limit))
    res = solve(sc)
    assert res.status == "solved", res.worst
    model = robot_model(sc.robot)
    assert reach(res.plan, model).min() >= limit - 1e-3
    rep = check_plan(res.plan, model)
    assert rep.passed, rep.text()
    flagged = {c.name: c for c in check_plan(free, model).checks}["arm_reach"]
    assert not flagged.passed and flagged.value == pytest.approx(1e3 * (limit - r_free), abs=1.0)
