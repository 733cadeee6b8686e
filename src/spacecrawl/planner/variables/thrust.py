"""Thrust u(t) in the body frame: N_b segments of three cubic pieces of equal duration T_b,j/3
(paper §3); the segment switch times are variables. With thrusters off every node is fixed to 0
(and the switch times to their guesses), which keeps one code path for both cases."""

from __future__ import annotations

from typing import Any

import numpy as np

from spacecrawl.planner.nlp import Problem
from spacecrawl.planner.splines import Piece, Spline
from spacecrawl.planner.timing import Timeline
from spacecrawl.planner.variables.durations import piece_ranges

PIECES_PER_SEGMENT = 3


def thrust_spline(prob: Problem, tl: Timeline, switch: list[Any], enabled: bool,
                  lo: np.ndarray, hi: np.ndarray) -> Spline:
    """lo/hi (3,): per-axis bounds of the net body-frame thrust, applied to the nodes."""
    nseg = tl.n_phases
    K = nseg * PIECES_PER_SEGMENT + 1
    lb, ub = (np.tile(lo, (K, 1)), np.tile(hi, (K, 1))) if enabled else (np.zeros((K, 3)), np.zeros((K, 3)))
    U = prob.variable("thrust.value", (K, 3), 0.0, lb, ub)
    Ud = prob.variable("thrust.deriv", (K, 3), 0.0, -np.inf if enabled else 0.0, np.inf if enabled else 0.0)
    pieces = []
    for j in range(nseg):
        s0, s1 = switch[j], switch[j + 1]
        dur = s1 - s0
        for k in range(PIECES_PER_SEGMENT):
            i = j * PIECES_PER_SEGMENT + k
            pieces.append(Piece(s0 + dur * k / PIECES_PER_SEGMENT, dur / PIECES_PER_SEGMENT,
                                U[i, :].T, Ud[i, :].T, U[i + 1, :].T, Ud[i + 1, :].T,
                                *piece_ranges(tl, j, k, PIECES_PER_SEGMENT)))
    return Spline("thrust", pieces)
