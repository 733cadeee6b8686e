"""Least reach: |(R^T (p_i - d_b) - m_i)_xy| >= r_i, at the kinematic box's sample times.

The box (kinematic_box.py) lets an EE reach its inner corner, towards the arm base m_i. There a
real arm folds: its forearm meets its own base or the body, the servos push against that contact,
and the body falls centimetres behind the plan (docs/decisions.md, "Least reach"). A robot config
sets r_i per mount (`min_reach`); arms without one get no rows, so the problem is unchanged.

Each (time, arm) sample is one function of the body piece's nodes, the EE position and the mount's
x-y position (constants), mapped like the box's samples (nlp.Problem.constrain_sampled)."""

from __future__ import annotations

import casadi as ca
import numpy as np

from spacecrawl.planner.constraints.kinematic_box import MARGIN, body_frame_offset, sample_groups
from spacecrawl.planner.nlp import Problem
from spacecrawl.planner.variables.base import BODY_PIECE_INPUTS, body_piece_inputs, sx_column

NAME = "arm_reach"


def squared_reach(s: float, index: int) -> ca.Function:
    """|(R^T (p - d))_xy - m_xy|^2 at local time s of a body piece, of one vector: the box's inputs
    (body piece nodes, duration, EE position), then the mount's x and y."""
    z = ca.SX.sym("z", BODY_PIECE_INPUTS + 5)
    off = body_frame_offset(s, index)(z[:BODY_PIECE_INPUTS + 3])
    d = off[:2] - z[BODY_PIECE_INPUTS + 3:]
    return ca.Function(f"{NAME}_at_{index}", [z], [ca.sumsqr(d)])


def add(prob: Problem, parts) -> None:
    arms, model = parts.arms, parts.model
    limited = [i for i in range(len(arms)) if model.min_reach[i] > 0]
    if not limited:
        return
    for j, (s, samples) in enumerate(sample_groups(parts, limited).items()):
        cols, lb = [], []
        for t, k, i in samples:
            bp, be = parts.base_pos.pieces[k], parts.base_euler.pieces[k]
            mount = model.mount_pos[i]
            cols.append(sx_column(body_piece_inputs(bp, be) + [arms[i].motion.at(t, 0), float(mount[0]), float(mount[1])]))
            lb.append((model.min_reach[i] + MARGIN) ** 2)
        prob.constrain_sampled(NAME, squared_reach(s, j), ca.horzcat(*cols), np.array(lb), np.full(len(lb), np.inf),
                               times=np.array([t for t, _, _ in samples]))
