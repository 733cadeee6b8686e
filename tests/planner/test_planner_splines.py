"""Hermite pieces and windowed segment selection agree with the packed NumPy evaluation."""

from __future__ import annotations

import casadi as ca
import numpy as np

from spacecrawl.planner.nlp import Problem
from spacecrawl.planner.splines import eval_packed, hermite
from spacecrawl.planner.timing import thrust_timeline
from spacecrawl.planner.variables.durations import switch_times
from spacecrawl.planner.variables.thrust import thrust_spline


def test_hermite_end_conditions():
    p0, v0, p1, v1, h = 1.0, -2.0, 3.0, 0.5, 0.7
    assert np.isclose(hermite(0.0, h, p0, v0, p1, v1), p0)
    assert np.isclose(hermite(1.0, h, p0, v0, p1, v1), p1)
    assert np.isclose(hermite(0.0, h, p0, v0, p1, v1, 1), v0)
    assert np.isclose(hermite(1.0, h, p0, v0, p1, v1, 1), v1)
    # second derivative = derivative of the first (finite differences)
    e = 1e-6
    d2 = (hermite(0.4 + e, h, p0, v0, p1, v1, 1) - hermite(0.4 - e, h, p0, v0, p1, v1, 1)) / (2 * e * h)
    assert np.isclose(d2, hermite(0.4, h, p0, v0, p1, v1, 2), rtol=1e-5)


def test_windowed_selection_matches_packed_evaluation():
    """Move the switch times inside their windows: the symbolic at(t) (few candidate pieces) and
    the packed table evaluation pick the same piece and value."""
    prob = Problem()
    tl = thrust_timeline(6.0, 3, window=0.5, min_phase=0.3)
    sw = switch_times(prob, "sw", tl)
    sp = thrust_spline(prob, tl, sw, True, -np.full(3, 20.0), np.full(3, 20.0))
    x = prob.xvec()
    ts = np.linspace(0.0, 6.0, 61)
    f = ca.Function("f", [x], [ca.horzcat(*[sp.at(float(t)) for t in ts]).T, sp.packed()])
    rng = np.random.default_rng(1)
    arr = prob.arrays()
    for _ in range(5):
        xv = rng.normal(size=prob.n_x) * 5
        lo, hi = arr["lbx"][:2], arr["ubx"][:2]
        xv[:2] = rng.uniform(lo, hi)  # switch times are the first block
        sym, table = (np.array(v) for v in f(xv))
        assert np.allclose(sym, eval_packed(table, ts), atol=1e-9)
