"""Centroidal dynamics (paper eqs. 3-4) at every body-spline knot:

    m d_b''            = sum_i f_i + R u
    I_w w' + w x I_w w = sum_i (p_i - c) x f_i + (d_b - c) x R u,   c = d_b + R com_offset,

with I_w = R I R^T (inertia about the whole-robot CoM at the nominal stance) and u the body-frame
thrust acting at the body origin. The whole-robot CoM offset enters the lever arms; the linear
equation uses the body origin's acceleration (the offset is 2.7 cm, its rotation-induced
acceleration is below 1e-4 m/s^2 here). Each knot is sampled once, from the piece that starts there
(the last knot from the piece that ends there); body_continuity makes the splines C2, so the
acceleration from the other side equals the same force and the residual stays small between knots.
Linear rows are divided by m and angular rows by the largest principal inertia, so both read as
accelerations (better IPOPT scaling). The residual is one function of a knot's inputs, applied at
every knot (nlp.Problem.constrain_sampled), so its derivatives are built once.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from spacecrawl.geometry.symbolic import euler_to_matrix as rotation
from spacecrawl.planner.kinematics import omega_casadi
from spacecrawl.planner.nlp import Problem
from spacecrawl.planner.splines import hermite
from spacecrawl.planner.variables.base import BODY_PIECE_INPUTS, body_piece, body_piece_inputs, sx_column

NAME = "dynamics"


def residual(parts, s: float) -> ca.Function:
    """The (linear, angular) residual in acceleration units at local time s in {0, 1} of a body
    piece, as a function of one vector: the piece's position and Euler nodes (p0, v0, p1, v1 each),
    its duration, the body thrust there, and each arm's EE position and force there."""
    m = parts.model.mass
    I_b = ca.DM(parts.model.inertia)
    b = BODY_PIECE_INPUTS
    z = ca.SX.sym("z", b + 3 + 6 * len(parts.arms))
    pos, eul, h = body_piece(z)
    u = z[b:b + 3]
    ee = [(z[b + 3 + 6 * i:b + 6 + 6 * i], z[b + 6 + 6 * i:b + 9 + 6 * i]) for i in range(len(parts.arms))]
    d, a = hermite(s, h, *pos, 0), hermite(s, h, *pos, 2)
    e, ed, edd = (hermite(s, h, *eul, k) for k in range(3))
    R = rotation(e)
    c = d + R @ ca.DM(parts.model.com_offset)
    fu = R @ u
    w, wd = omega_casadi(e, ed, edd)
    Iw = R @ I_b @ R.T
    force, torque = fu, ca.cross(d - c, fu)
    for p, f in ee:
        force = force + f
        torque = torque + ca.cross(p - c, f)
    lin = (m * a - force) / m
    ang = (Iw @ wd + ca.cross(w, Iw @ w) - torque) / float(np.max(np.diag(parts.model.inertia)))
    return ca.Function(f"{NAME}_at_{int(s)}", [z], [ca.vertcat(lin, ang)])


def inputs(parts, k: int, s: float) -> ca.SX:
    """residual's input vector at local time s of body piece k (the knot it starts or ends at)."""
    bp, be = parts.base_pos.pieces[k], parts.base_euler.pieces[k]
    t = float(parts.knots[k] if s == 0 else parts.knots[k + 1])
    vals = body_piece_inputs(bp, be) + [parts.thrust.at(t, 0)]
    for arm in parts.arms:
        vals += [arm.motion.at(t, 0), arm.force.at(t, 0)]
    return sx_column(vals)


def add(prob: Problem, parts) -> None:
    n = len(parts.base_pos.pieces)
    for s, pieces, times in ((0.0, range(n), parts.knots[:n]), (1.0, [n - 1], parts.knots[n:])):
        prob.constrain_sampled(NAME, residual(parts, s), ca.horzcat(*[inputs(parts, k, s) for k in pieces]), 0.0, 0.0,
                               times=np.repeat(times, 6))
