"""Phase durations T_i,j (and thrust segment durations T_b,j) as switch-time variables.

The durations are parametrized by the times at which phases switch, s_1..s_{P-1}, with s_0 = 0 and
s_P = T fixed: T_i,j = s_j+1 - s_j, so sum_j T_i,j = T holds by construction, and each sample
depends on the two switch times around it instead of on every earlier duration (which is what
made the prototype's Jacobian dense). Each s_j is bounded to its window (see timing.py), which
also keeps every duration >= min_phase without extra constraint rows.
"""

from __future__ import annotations

from typing import Any

from spacecrawl.planner.nlp import Problem
from spacecrawl.planner.timing import Timeline


def switch_times(prob: Problem, name: str, tl: Timeline, fixed: bool = False) -> list[Any]:
    """Switch-time expressions s_0..s_P; the interior ones are variables (bounds = window)."""
    inner = tl.guess[1:-1]
    if len(inner) == 0:
        return [float(tl.guess[0]), float(tl.guess[-1])]
    lo, hi = tl.bounds()
    if fixed:
        lo, hi = tl.guess, tl.guess
    s = prob.variable(name, (len(inner),), x0=inner, lb=lo[1:-1], ub=hi[1:-1])
    return [float(tl.guess[0])] + [s[j] for j in range(len(inner))] + [float(tl.guess[-1])]


def piece_ranges(tl: Timeline, j: int, k: int, n: int) -> tuple[tuple[float, float], tuple[float, float]]:
    """Where piece k of n in phase j can start and end: convex combinations of the two switch
    windows, so within +-window of the guess."""
    lo, hi = tl.bounds()

    def at(frac: float) -> tuple[float, float]:
        return ((1 - frac) * lo[j] + frac * lo[j + 1], (1 - frac) * hi[j] + frac * hi[j + 1])

    return at(k / n), at((k + 1) / n)
