"""Per-arm EE motion p_i(t) and contact force f_i(t), partitioned by the arm's phases.

Motion: one constant per contact phase (so the EE is fixed while docked, p_dot = 0 exactly),
`n` cubic pieces per swing that start and end at the neighbouring contact positions at rest.
Force: `n` cubic pieces per contact phase, zero at lift-off and touch-down (as TOWR: the force
spline is then continuous through the phase switches), identically zero in swing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from spacecrawl.planner.nlp import Problem
from spacecrawl.planner.splines import Piece, Spline
from spacecrawl.planner.timing import Timeline
from spacecrawl.planner.variables.durations import piece_ranges


@dataclass
class ArmSplines:
    arm: str
    timeline: Timeline
    switch: list[Any]  # s_0..s_P
    motion: Spline
    force: Spline
    contact_pos: list[Any] = field(default_factory=list)  # SX (3,) per contact phase
    contact_pos_fixed: list[bool] = field(default_factory=list)
    swing_pieces: list[list[int]] = field(default_factory=list)  # motion piece indices per swing phase
    force_pieces: list[list[int]] = field(default_factory=list)  # force piece indices per contact phase


def arm_splines(prob: Problem, arm: str, tl: Timeline, switch: list[Any], n: int,
                contact_guess: list[np.ndarray], first_fixed: np.ndarray | None,
                start_free: np.ndarray | None, lift: float) -> ArmSplines:
    """Build arm `arm`'s variables.

    contact_guess: one guess per contact phase. first_fixed: the docked start position (fixes the
    first contact). start_free: the EE start position when the arm starts free (first phase swing).
    """
    n_contacts = sum(tl.contact)
    lb = np.full((n_contacts, 3), -np.inf)
    ub = np.full((n_contacts, 3), np.inf)
    guess = np.array(contact_guess, float).reshape(n_contacts, 3)
    fixed = [False] * n_contacts
    if first_fixed is not None:
        lb[0] = ub[0] = guess[0] = first_fixed
        fixed[0] = True
    C = prob.variable(f"ee.{arm}.contact_pos", (n_contacts, 3), guess, lb, ub)
    out = ArmSplines(arm, tl, switch, Spline(f"ee.{arm}.pos", []), Spline(f"ee.{arm}.force", []),
                     [C[k, :].T for k in range(n_contacts)], fixed)
    zero = ca.SX.zeros(3, 1)
    ci = 0  # index of the next contact phase
    for j, is_contact in enumerate(tl.contact):
        s0, s1 = switch[j], switch[j + 1]
        dur = s1 - s0
        full = piece_ranges(tl, j, 0, 1)
        if is_contact:
            c = out.contact_pos[ci]
            out.motion.pieces.append(Piece(s0, dur, c, zero, c, zero, *full, kind="const"))
            # force pieces with zero ends
            F = prob.variable(f"ee.{arm}.force[{ci}].value", (n - 1, 3), 0.0)
            Fd = prob.variable(f"ee.{arm}.force[{ci}].deriv", (n - 1, 3), 0.0)
            nodes = [(zero, zero)] + [(F[k, :].T, Fd[k, :].T) for k in range(n - 1)] + [(zero, zero)]
            out.force_pieces.append(_chain(out.force.pieces, nodes, s0, dur, tl, j))
            ci += 1
        else:
            if ci > 0:
                a_pos = out.contact_pos[ci - 1]
            else:  # free start: a fixed variable, so the built problem does not depend on the pose
                sf = np.asarray(start_free, float)
                a_pos = prob.variable(f"ee.{arm}.start_pos", (3,), sf, sf, sf)
            a_guess = guess[ci - 1] if ci > 0 else np.asarray(start_free, float)
            b_pos, b_guess = out.contact_pos[ci], guess[ci]
            g_dur = tl.guess[j + 1] - tl.guess[j]
            fr = np.arange(1, n) / n
            gp = a_guess + np.outer(fr, b_guess - a_guess)
            gp[:, 2] += lift * np.sin(np.pi * fr)
            gv = np.tile((b_guess - a_guess) / g_dur, (n - 1, 1))
            gv[:, 2] += lift * np.pi / g_dur * np.cos(np.pi * fr)
            P = prob.variable(f"ee.{arm}.swing[{j}].value", (n - 1, 3), gp)
            V = prob.variable(f"ee.{arm}.swing[{j}].deriv", (n - 1, 3), gv)
            nodes = [(a_pos, zero)] + [(P[k, :].T, V[k, :].T) for k in range(n - 1)] + [(b_pos, zero)]
            out.swing_pieces.append(_chain(out.motion.pieces, nodes, s0, dur, tl, j))
            out.force.pieces.append(Piece(s0, dur, zero, zero, zero, zero, *full, kind="zero"))
    return out


def _chain(pieces: list, nodes: list, s0: float, dur: float, tl, j: int) -> list[int]:
    """Append len(nodes) - 1 equal cubic Hermite pieces joining (value, derivative) nodes across
    phase j (start s0, duration dur) to `pieces`; return their indices."""
    n = len(nodes) - 1
    idx = []
    for k in range(n):
        a, b = nodes[k], nodes[k + 1]
        idx.append(len(pieces))
        pieces.append(Piece(s0 + dur * k / n, dur / n, a[0], a[1], b[0], b[1], *piece_ranges(tl, j, k, n)))
    return idx
