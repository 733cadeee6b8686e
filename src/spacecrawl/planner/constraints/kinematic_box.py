"""Kinematic box (paper eq. 2): |R^T (p_i - d_b) - p_ni| <= xi_i per axis, every disc.box_dt s.
The box keeps each EE in its arm's reach and the arms in non-overlapping regions."""

from __future__ import annotations

import casadi as ca
import numpy as np

from spacecrawl.planner.kinematics import rotation
from spacecrawl.planner.nlp import Problem

NAME = "kinematic_box"
MARGIN = 0.005  # m: the sampled box is this much smaller, so the EE stays inside between samples


def add(prob: Problem, parts) -> None:
    rows, lb, ub = [], [], []
    for t in parts.box_times:
        t = float(t)
        d = parts.base_pos.at(t, 0)
        R = rotation(parts.base_euler.at(t, 0))
        for i, arm in enumerate(parts.arms):
            rows.append(R.T @ (arm.motion.at(t, 0) - d))
            pn, xi = parts.model.nominal_ee[i], parts.model.box_half_size[i]
            lb.append(pn - xi + MARGIN)
            ub.append(pn + xi - MARGIN)
    prob.constrain(NAME, ca.vertcat(*rows), np.concatenate(lb), np.concatenate(ub),
                   times=np.repeat(parts.box_times, 3 * len(parts.arms)))
