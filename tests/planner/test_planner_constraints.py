"""Each constraint family's residual is ~0 at a point known to be feasible, and responds to a
violation by the expected amount (small problems: T = 10 s, two contacts per arm)."""

from __future__ import annotations

import numpy as np
import pytest
from test_planner_common import family_rows, small_scenario

from spacecrawl.planner.constraints import (body_continuity, contact_surface, dynamics, gait_order, kinematic_box,
                                             surface_extent, swing_clearance, thrusters)
from spacecrawl.planner.formulation import build


@pytest.fixture(scope="module")
def rest():
    """Start = goal, at rest: the initial guess (forces 0, thrust 0, EEs at stance, swings lifted)
    is exactly feasible for every family."""
    sc = small_scenario(dx=0.0)
    f = build(sc)
    return f, f.prob.arrays()["x0"].copy()


def within(vals, lb, ub, tol=1e-9):
    return np.all(vals >= lb - tol) and np.all(vals <= ub + tol)


@pytest.mark.parametrize("fam", [dynamics, body_continuity, kinematic_box, contact_surface, surface_extent,
                                 swing_clearance, thrusters, gait_order])
def test_family_feasible_at_rest(rest, fam):
    f, x = rest
    vals, lb, ub = family_rows(f.prob, fam.NAME, x)
    assert len(vals) > 0
    assert within(vals, lb, ub)


def test_dynamics_thrust_only_motion(rest):
    """Body accelerating along z under a constant thrust Uz (collinear with the CoM offset, so no
    torque): d(t) = d0 + Uz/(2m) t^2 satisfies m a = R u at every sample."""
    f, x0 = rest
    x = x0.copy()
    prob, m = f.prob, f.parts.model.mass
    Uz = 5.0
    tk = f.parts.knots
    b = prob.blocks["base_pos.value"]
    v = prob.blocks["base_pos.deriv"]
    P = x[b.offset:b.offset + 3 * len(tk)].reshape(-1, 3)
    P[:, 2] = 0.65 + 0.5 * Uz / m * tk ** 2
    x[b.offset:b.offset + 3 * len(tk)] = P.ravel()
    V = np.zeros((len(tk), 3))
    V[:, 2] = Uz / m * tk
    x[v.offset:v.offset + 3 * len(tk)] = V.ravel()
    u = prob.blocks["thrust.value"]
    U = x[u.offset:u.offset + int(np.prod(u.shape))].reshape(u.shape)
    U[:, 2] = Uz
    x[u.offset:u.offset + U.size] = U.ravel()
    vals, _, _ = family_rows(prob, dynamics.NAME, x)
    assert np.abs(vals).max() < 1e-9
    # a wrong thrust leaves a linear residual of exactly dU/m on the z rows
    U[:, 2] = Uz + 1.0
    x[u.offset:u.offset + U.size] = U.ravel()
    vals, _, _ = family_rows(prob, dynamics.NAME, x)
    lin_z = vals.reshape(-1, 6)[:, 2]
    assert np.allclose(lin_z, -1.0 / m, atol=1e-9)


def test_contact_surface_residual_is_height_error(rest):
    f, x0 = rest
    x = x0.copy()
    # the second contact of LF is free (the first is fixed by bounds): lift it 1 cm
    blk = f.prob.blocks["ee.LF.contact_pos"]
    x[blk.offset + 3 * 1 + 2] += 0.01
    vals, lb, ub = family_rows(f.prob, contact_surface.NAME, x)
    assert np.isclose(np.abs(vals).max(), 0.01)


def test_box_detects_overreach(rest):
    f, x0 = rest
    x = x0.copy()
    blk = f.prob.blocks["base_pos.value"]
    x[blk.offset:blk.offset + 3 * 3:3] += 0.3  # first three knots 0.3 m along x: EEs leave the box
    vals, lb, ub = family_rows(f.prob, kinematic_box.NAME, x)
    assert not within(vals, lb, ub)
    over = np.maximum(vals - ub, lb - vals).max()
    assert 0.05 < over < 0.3 + 1e-9


def test_swing_clearance_detects_low_swing(rest):
    f, x0 = rest
    x = x0.copy()
    name = next(n for n in f.prob.blocks if n.startswith("ee.LH.swing") and n.endswith(".value"))
    blk = f.prob.blocks[name]
    n = int(np.prod(blk.shape))
    P = x[blk.offset:blk.offset + n].reshape(blk.shape)
    P[:, 2] = 0.0  # interior swing nodes on the surface
    x[blk.offset:blk.offset + n] = P.ravel()
    vals, lb, ub = family_rows(f.prob, swing_clearance.NAME, x)
    assert not within(vals, lb, ub)


def test_thrust_bounds_between_nodes(rest):
    f, x0 = rest
    x = x0.copy()
    d = f.prob.blocks["thrust.deriv"]
    x[d.offset] = 600.0  # a steep node derivative overshoots 20 N between the nodes
    vals, lb, ub = family_rows(f.prob, thrusters.NAME, x)
    assert not within(vals, lb, ub)


def test_solution_satisfies_every_family():
    from test_planner_common import solved

    r = solved(True)
    for fam in (dynamics, kinematic_box, contact_surface, swing_clearance, thrusters, gait_order):
        vals, lb, ub = family_rows(r.form.prob, fam.NAME, r.x)
        assert within(vals, lb, ub, tol=1e-6), fam.NAME


def test_gait_order_detects_overlapping_swings(rest):
    """LF swings right after LH in the crawl order: lifting LF off 0.05 s before LH touches down
    gives a residual of -0.05 s."""
    f, x0 = rest
    x = x0.copy()
    blk = f.prob.blocks["ee.LF.switch"]
    x[blk.offset] -= 0.05  # LF lift-off
    vals, lb, ub = family_rows(f.prob, gait_order.NAME, x)
    assert np.isclose(vals.min(), -0.05)
    assert np.isclose(np.sort(vals)[1], 0.0)


def test_foothold_beyond_the_plate_edge_violates_surface_extent(rest):
    f, x0 = rest
    vals, lb, ub = family_rows(f.prob, surface_extent.NAME, x0)
    assert len(vals) > 0 and within(vals, lb, ub)
    x = x0.copy()
    blk = f.prob.blocks["ee.LF.contact_pos"]
    rx = f.parts.surface.extent[0]
    x[blk.offset + 3 * 1] = rx + 0.1  # the second LF foothold 10 cm beyond the +x edge
    vals, lb, ub = family_rows(f.prob, surface_extent.NAME, x)
    assert not within(vals, lb, ub)
    assert np.isclose((vals - ub).max(), 0.1 + surface_extent.MARGIN)


def test_start_off_a_small_plate_is_refused(tmp_path, capsys):
    from spacecrawl.cli import main
    text = ('duration = 10.0\n[start]\nbase_pos = [0, 0, 0.65]\n[goal]\nbase_pos = [0.1, 0, 0.65]\n'
            '[surface]\ntype = "flat"\nextent = [0.2, 0.2]\n')
    path = tmp_path / "small_plate.toml"
    path.write_text(text)
    rc = main(["plan", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1 and "off the surface" in err[0]
    assert not (tmp_path / "out").exists()


def test_body_continuity_is_the_jump_in_acceleration(rest):
    """Moving one interior body-position node's derivative changes the acceleration on both sides
    of that knot by different amounts: the continuity row there reads the jump."""
    f, x0 = rest
    x = x0.copy()
    v = f.prob.blocks["base_pos.deriv"]
    k = 5
    x[v.offset + 3 * k] += 0.01  # vx at knot k
    vals, lb, ub = family_rows(f.prob, body_continuity.NAME, x)
    h = float(f.parts.knots[1] - f.parts.knots[0])
    rows = vals.reshape(2, -1, 3)[0]  # position rows come first, one per interior knot
    # Hermite second derivatives: at the end of piece k-1 the node derivative enters with 4/h, at
    # the start of piece k with -4/h: a jump of 8/h per unit of vx at knot k (row k-1)
    assert np.isclose(rows[k - 1, 0], 8 / h * 0.01)
    assert np.allclose(np.delete(rows[:, 0], [k - 2, k - 1, k]), 0.0)
