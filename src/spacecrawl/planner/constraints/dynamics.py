"""Centroidal dynamics (paper eqs. 3-4) at both ends of every body-spline piece:

    m d_b''            = sum_i f_i + R u
    I_w w' + w x I_w w = sum_i (p_i - c) x f_i + (d_b - c) x R u,   c = d_b + R com_offset,

with I_w = R I R^T (inertia about the whole-robot CoM at the nominal stance) and u the body-frame
thrust acting at the body origin. The whole-robot CoM offset enters the lever arms; the linear
equation uses the body origin's acceleration (the offset is 2.7 cm, its rotation-induced
acceleration is below 1e-4 m/s^2 here). Each knot is sampled once, from the piece that starts there
(the last knot from the piece that ends there); body_continuity makes the splines C2, so the
acceleration from the other side equals the same force and the residual stays small between knots.
Linear rows are divided by m and angular rows by the largest principal inertia, so both read as
accelerations (better IPOPT scaling).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from spacecrawl.planner.kinematics import omega_casadi, rotation
from spacecrawl.planner.nlp import Problem

NAME = "dynamics"


def residual(parts, k: int, s: float):
    """(linear, angular) residual at local time s in {0, 1} of body piece k, in acceleration units."""
    m = parts.model.mass
    I_b = ca.DM(parts.model.inertia)
    bp, be = parts.base_pos.pieces[k], parts.base_euler.pieces[k]
    t = float(parts.knots[k] if s == 0 else parts.knots[k + 1])
    d, a = bp.local(s, 0), bp.local(s, 2)
    e, ed, edd = be.local(s, 0), be.local(s, 1), be.local(s, 2)
    R = rotation(e)
    c = d + R @ ca.DM(parts.model.com_offset)
    fu = R @ parts.thrust.at(t, 0)
    w, wd = omega_casadi(e, ed, edd)
    Iw = R @ I_b @ R.T
    force, torque = fu, ca.cross(d - c, fu)
    for arm in parts.arms:
        f = arm.force.at(t, 0)
        force = force + f
        torque = torque + ca.cross(arm.motion.at(t, 0) - c, f)
    lin = (m * a - force) / m
    ang = (Iw @ wd + ca.cross(w, Iw @ w) - torque) / float(np.max(np.diag(parts.model.inertia)))
    return lin, ang


def add(prob: Problem, parts) -> None:
    rows = []
    n = len(parts.base_pos.pieces)
    for k in range(n):
        rows += list(residual(parts, k, 0.0))
    rows += list(residual(parts, n - 1, 1.0))
    prob.constrain(NAME, ca.vertcat(*rows), 0.0, 0.0, times=np.repeat(parts.knots, 6))
