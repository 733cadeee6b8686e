"""Body position d_b and Euler angles phi_b: cubic Hermite splines on fixed knots.

Node values and derivatives are the variables. Start and goal pose, the start velocity (zero,
the paper's initial rest, unless a replan starts in motion) and rest at the goal are bounds on the
first and last nodes.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from spacecrawl.planner.nlp import Problem
from spacecrawl.planner.splines import Piece, Spline


def smoothstep(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quintic 0->1 profile and its derivative (for initial guesses)."""
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10 - 15 * s + 6 * s * s), 30 * s ** 2 * (1 - s) ** 2


def knots(T: float, dt: float) -> np.ndarray:
    n = max(2, int(np.ceil(T / dt - 1e-9)))
    return np.linspace(0.0, T, n + 1)


def body_spline(prob: Problem, name: str, tk: np.ndarray, guess: np.ndarray, guess_d: np.ndarray,
                start: np.ndarray, goal: np.ndarray, start_d: np.ndarray | None = None) -> Spline:
    """A 3-D spline with knots tk; guess (K+1, 3) values and derivatives at the knots; start_d the
    derivative at t = 0 (default 0: at rest)."""
    start_d = np.zeros(3) if start_d is None else np.asarray(start_d, float)
    K = len(tk)
    lb_p, ub_p = np.full((K, 3), -np.inf), np.full((K, 3), np.inf)
    lb_p[0] = ub_p[0] = start
    lb_p[-1] = ub_p[-1] = goal
    lb_v, ub_v = np.full((K, 3), -np.inf), np.full((K, 3), np.inf)
    lb_v[0] = ub_v[0] = start_d
    lb_v[-1] = ub_v[-1] = 0.0
    gp = guess.copy()
    gp[0], gp[-1] = start, goal
    gv = guess_d.copy()
    gv[0], gv[-1] = start_d, 0.0
    P = prob.variable(f"{name}.value", (K, 3), gp, lb_p, ub_p)
    V = prob.variable(f"{name}.deriv", (K, 3), gv, lb_v, ub_v)
    pieces = [Piece(float(tk[k]), float(tk[k + 1] - tk[k]), P[k, :].T, V[k, :].T, P[k + 1, :].T, V[k + 1, :].T,
                    (float(tk[k]),) * 2, (float(tk[k + 1]),) * 2) for k in range(K - 1)]
    return Spline(name, pieces)


BODY_PIECE_INPUTS = 25  # a body piece as function inputs: position and Euler nodes (p0, v0, p1, v1), duration


def body_piece_inputs(pos: Piece, euler: Piece) -> list:
    """The BODY_PIECE_INPUTS values of body piece pair (pos, euler), in body_piece's order."""
    return [pos.p0, pos.v0, pos.p1, pos.v1, euler.p0, euler.v0, euler.p1, euler.v1, pos.dur]


def sx_column(values: list) -> ca.SX:
    """The values (SX columns and numbers) stacked into one SX column. One vertcat and at most one
    conversion: wrapping each value in ca.SX first costs about 6x as much (measured: 594 against 96
    us per kinematic-box sample, 1.8 s of crawl-3m's build)."""
    col = ca.vertcat(*values)
    return col if isinstance(col, ca.SX) else ca.SX(col)


def body_piece(z):
    """The first BODY_PIECE_INPUTS entries of a function input z as ((p0, v0, p1, v1) of the
    position, the same of the Euler angles, duration), for splines.hermite."""
    nodes = [z[3 * k:3 * k + 3] for k in range(8)]
    return tuple(nodes[:4]), tuple(nodes[4:]), z[24]

