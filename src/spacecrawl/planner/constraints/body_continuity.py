"""C2 body splines: at every interior knot the second derivatives of the body position and Euler
angle splines agree from both sides (linear rows in the node values).

With these rows the centroidal dynamics need sampling on one side of each knot only: the same forces
act on both sides, so the two-sided samples the formulation used before asked exactly this
(measured on case1-x: the same cost, half the dynamics rows and half the Hessian to build)."""

from __future__ import annotations

import casadi as ca
import numpy as np

from spacecrawl.planner.nlp import Problem

NAME = "body_continuity"


def add(prob: Problem, parts) -> None:
    rows = []
    for sp in (parts.base_pos, parts.base_euler):
        for left, right in zip(sp.pieces, sp.pieces[1:]):
            rows.append(left.local(1.0, 2) - right.local(0.0, 2))
    if rows:
        inner = np.repeat(parts.knots[1:-1], 3)
        prob.constrain(NAME, ca.vertcat(*rows), 0.0, 0.0, times=np.tile(inner, 2))
