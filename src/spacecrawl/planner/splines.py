"""Cubic Hermite splines whose pieces may have variable start times and durations.

One piece is the cubic of paper eq. (hermit): value and derivative at both ends (p0, v0, p1, v1)
over a duration h. A spline is a list of contiguous pieces. Each piece carries
  - symbolic `start` and `dur` (numbers for the body spline, expressions of the switch-time
    variables for EE motion, EE force and thrust), and
  - numeric bounds on where its start and end can lie (`start_range`, `end_range`), known at
    build time because every switch time is bounded to a window around its initial guess.
Those bounds are what keeps evaluation at a global time t cheap: only the few pieces that can
contain t enter the expression (`at`), instead of an if_else over every piece.

The same pieces, packed into a (P, 14) numeric table [start, dur, p0, v0, p1, v1], are what a plan
file stores to rebuild the splines (`eval_packed`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

PACK_WIDTH = 14  # start, dur, p0(3), v0(3), p1(3), v1(3)


def hermite(s: Any, h: Any, p0: Any, v0: Any, p1: Any, v1: Any, deriv: int = 0) -> Any:
    """Cubic Hermite value (deriv 0), first or second time derivative at normalized time s in [0, 1].

    Works for CasADi and NumPy operands alike (s may be an array broadcasting against p's)."""
    if any(isinstance(a, ca.SX) for a in (s, h, p0, v0, p1, v1)):
        # one call of a CasADi function, inlined in C++: the same expression as the formula below,
        # built about 10x faster than by its ~20 operator calls from Python (most of a problem build)
        return _hermite_function(deriv)(s, h, p0, v0, p1, v1)
    return _hermite(s, h, p0, v0, p1, v1, deriv)


@lru_cache(maxsize=None)
def _hermite_function(deriv: int) -> Any:
    s, h = ca.SX.sym("s"), ca.SX.sym("h")
    p0, v0, p1, v1 = (ca.SX.sym(n, 3) for n in ("p0", "v0", "p1", "v1"))
    return ca.Function(f"hermite_{deriv}", [s, h, p0, v0, p1, v1], [_hermite(s, h, p0, v0, p1, v1, deriv)])


def _hermite(s: Any, h: Any, p0: Any, v0: Any, p1: Any, v1: Any, deriv: int = 0) -> Any:
    if deriv == 0:
        s2, s3 = s * s, s * s * s
        return (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * h * v0 + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * h * v1
    if deriv == 1:
        s2 = s * s
        return ((6 * s2 - 6 * s) * p0 + (3 * s2 - 4 * s + 1) * h * v0 + (-6 * s2 + 6 * s) * p1
                + (3 * s2 - 2 * s) * h * v1) / h
    if deriv == 2:
        return ((12 * s - 6) * p0 + (6 * s - 4) * h * v0 + (-12 * s + 6) * p1 + (6 * s - 2) * h * v1) / (h * h)
    raise ValueError(f"deriv must be 0, 1 or 2, got {deriv}")


@dataclass
class Piece:
    start: Any  # SX scalar or float
    dur: Any
    p0: Any  # SX (3,1)
    v0: Any
    p1: Any
    v1: Any
    start_range: tuple[float, float]
    end_range: tuple[float, float]
    kind: str = "cubic"  # "cubic" | "const" (p0 == p1, v = 0) | "zero"

    def local(self, s: float, deriv: int = 0) -> Any:
        """The piece at normalized time s (a number), as an expression."""
        if self.kind == "zero" or (self.kind == "const" and deriv > 0):
            return ca.SX.zeros(3, 1)
        if self.kind == "const":
            return self.p0
        return hermite(s, self.dur, self.p0, self.v0, self.p1, self.v1, deriv)

    def may_contain(self, t: float) -> bool:
        return self.start_range[0] - 1e-12 <= t <= self.end_range[1] + 1e-12

    def certain_end(self) -> bool:
        return self.end_range[0] == self.end_range[1]


class Spline:
    """A contiguous sequence of pieces covering [0, T]."""

    def __init__(self, name: str, pieces: list[Piece]):
        self.name, self.pieces = name, pieces
        self._memo: dict[tuple[float, int], Any] = {}  # shared subexpressions across families

    def candidates(self, t: float) -> list[int]:
        c = [i for i, p in enumerate(self.pieces) if p.may_contain(t)]
        if not c:
            raise ValueError(f"{self.name}: no piece can contain t = {t}")
        return c

    def at(self, t: float, deriv: int = 0) -> Any:
        """Expression for the spline at global time t (a number).

        Candidates are ordered in time and contiguous, so the nested if_else picks the first
        candidate whose (variable) end lies after t. A single candidate needs no if_else."""
        key = (float(t), deriv)
        if key in self._memo:
            return self._memo[key]
        cand = self.candidates(t)
        expr = self._piece_at(cand[-1], t, deriv)
        for i in reversed(cand[:-1]):
            p = self.pieces[i]
            end = p.start + p.dur
            expr = ca.if_else(t < end, self._piece_at(i, t, deriv), expr)
        self._memo[key] = expr
        return expr

    def lift(self, prob: Any, times: np.ndarray) -> None:
        """Make the spline's values at `times` variables of their own, tied to the spline by
        equality rows, so that every family sampling it there (at(t)) reads the variable.

        A product such as (p_i - c) x f_i(t) then couples 3 force values with the lever arm
        instead of every node and switch time that f_i(t) is built from: a sparser, smaller
        Hessian. Samples that are constant or already a plain variable are left alone."""
        keep = []
        for t in times:
            e = self.at(float(t), 0)
            if not (e.is_constant() or all(e[k].is_symbolic() for k in range(e.numel()))):
                keep.append((float(t), e))
        if not keep:
            return
        exprs = ca.horzcat(*[e for _, e in keep]).T  # (K, 3)
        guess = np.array(ca.Function("guess", [prob.xvec()], [exprs])(np.concatenate(prob.x0)))
        V = prob.lifted_variable(f"{self.name}.samples", exprs, guess, np.array([t for t, _ in keep]))
        for k, (t, _) in enumerate(keep):
            self._memo[(t, 0)] = V[k, :].T

    def _piece_at(self, i: int, t: float, deriv: int) -> Any:
        p = self.pieces[i]
        if p.kind == "zero" or (p.kind == "const" and deriv > 0):
            return ca.SX.zeros(3, 1)
        if p.kind == "const":
            return p.p0
        return hermite((t - p.start) / p.dur, p.dur, p.p0, p.v0, p.p1, p.v1, deriv)

    def packed(self) -> Any:
        """(P, 14) expression: one row [start, dur, p0, v0, p1, v1] per piece."""
        rows = [ca.horzcat(ca.SX(p.start), ca.SX(p.dur), ca.SX(p.p0).T, ca.SX(p.v0).T,
                           ca.SX(p.p1).T, ca.SX(p.v1).T) for p in self.pieces]
        return ca.vertcat(*rows)


def eval_packed(table: np.ndarray, t: np.ndarray, deriv: int = 0) -> np.ndarray:
    """Evaluate a packed spline table (P, 14) at times t (K,), returning (K, 3)."""
    table = np.asarray(table, float)
    t = np.asarray(t, float)
    starts = table[:, 0]
    idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(table) - 1)
    row = table[idx]
    h = np.maximum(row[:, 1], 1e-12)
    s = np.clip((t - row[:, 0]) / h, 0.0, 1.0)[:, None]
    return hermite(s, h[:, None], row[:, 2:5], row[:, 5:8], row[:, 8:11], row[:, 11:14], deriv)
