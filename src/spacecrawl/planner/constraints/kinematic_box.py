"""Kinematic box (paper eq. 2): |R^T (p_i - d_b) - p_ni| <= xi_i per axis, every disc.box_dt s.
The box keeps each EE in its arm's reach and the arms in non-overlapping regions. Each (time, arm)
sample is one function of the body piece's nodes and the EE position (nlp.Problem.constrain_sampled),
one function per local time in the piece."""

from __future__ import annotations

import casadi as ca
import numpy as np

from spacecrawl.geometry.symbolic import euler_to_matrix as rotation
from spacecrawl.planner.nlp import Problem
from spacecrawl.planner.splines import hermite
from spacecrawl.planner.variables.base import BODY_PIECE_INPUTS, body_piece, body_piece_inputs, sx_column

NAME = "kinematic_box"
MARGIN = 0.005  # m: the sampled box is this much smaller, so the EE stays inside between samples


def body_frame_offset(s: float, index: int) -> ca.Function:
    """R^T (p - d) at local time s of a body piece, as a function of one vector: the piece's
    position and Euler nodes (p0, v0, p1, v1 each), its duration and the EE position p. `index`
    names the function: a CasADi name cannot hold the digits of a fractional s."""
    z = ca.SX.sym("z", BODY_PIECE_INPUTS + 3)
    pos, eul, h = body_piece(z)
    p = z[BODY_PIECE_INPUTS:]
    d, e = hermite(s, h, *pos, 0), hermite(s, h, *eul, 0)
    return ca.Function(f"{NAME}_at_{index}", [z], [rotation(e).T @ (p - d)])


def sample_groups(parts, arm_ids) -> dict[float, list[tuple[float, int, int]]]:
    """The box's sample times grouped by their local time in a body piece: local time ->
    (t, piece, arm) for every arm in `arm_ids`, one sampled function per local time."""
    knots, n = parts.knots, len(parts.knots) - 1
    groups: dict[float, list[tuple[float, int, int]]] = {}
    for t in parts.box_times:
        k = min(int(np.searchsorted(knots, t, side="right")) - 1, n - 1)
        s = round(float((t - knots[k]) / (knots[k + 1] - knots[k])), 9)
        groups.setdefault(s, []).extend((float(t), k, i) for i in arm_ids)
    return groups


def add(prob: Problem, parts) -> None:
    arms = parts.arms
    for j, (s, samples) in enumerate(sample_groups(parts, range(len(arms))).items()):
        cols, lb, ub = [], [], []
        for t, k, i in samples:
            bp, be = parts.base_pos.pieces[k], parts.base_euler.pieces[k]
            cols.append(sx_column(body_piece_inputs(bp, be) + [arms[i].motion.at(t, 0)]))
            pn, xi = parts.model.nominal_ee[i], parts.model.box_half_size[i]
            lb.append(pn - xi + MARGIN)
            ub.append(pn + xi - MARGIN)
        prob.constrain_sampled(NAME, body_frame_offset(s, j), ca.horzcat(*cols), np.concatenate(lb), np.concatenate(ub),
                               times=np.repeat([t for t, _, _ in samples], 3))
