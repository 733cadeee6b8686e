"""Shared small planning problems for the planner tests (short horizon, two contacts per arm),
solved once per test session."""

from __future__ import annotations

import dataclasses
from functools import lru_cache

import casadi as ca
import numpy as np

from spacecrawl.planner.scenario import load_scenario


def small_scenario(thrusters: bool = True, dx: float = 0.15, T: float = 10.0):
    sc = load_scenario("case1-x")
    g = dataclasses.replace(sc.gait, contacts=2, lead_in=1.5, lead_out=1.5, window=0.1)
    return dataclasses.replace(sc, name="small", duration=T, goal_pos=(dx, 0.0, 0.65), gait=g,
                               thrusters=dataclasses.replace(sc.thrusters, enabled=thrusters, segments=2),
                               solver=dataclasses.replace(sc.solver, print_level=0))


@lru_cache(maxsize=4)
def solved(thrusters: bool = True):
    from spacecrawl.planner.solve import solve

    return solve(small_scenario(thrusters))


def family_rows(prob, family: str, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(values, lower, upper) of one constraint family at x (lifted samples made consistent with
    the splines that x sets)."""
    x = prob.complete(x)
    arr = prob.arrays()
    g = ca.Function("g", [prob.xvec()], [prob.gvec()])
    vals = np.array(g(x)).ravel()
    sel = np.zeros(len(vals), bool)
    for fam, first, n in prob.g_names:
        if fam == family:
            sel[first:first + n] = True
    return vals[sel], arr["lbg"][sel], arr["ubg"][sel]


def test_small_problem_solves():
    r = solved(True)
    assert r.status == "solved", r.worst
    assert np.allclose(r.plan.base_pos[-1], [0.15, 0.0, 0.65], atol=1e-6)


def test_mumps_scaling_reaches_ipopt():
    from spacecrawl.planner.scenario import parse_scenario
    from spacecrawl.planner.solve import ipopt_options

    sc = small_scenario()
    assert ipopt_options(sc, False)["ipopt.mumps_scaling"] == 0  # default: off (measured faster)
    data = {"duration": 10.0, "start": {"base_pos": [0, 0, 0.65]}, "goal": {"base_pos": [0.1, 0, 0.65]},
            "solver": {"mumps_scaling": 77}}
    assert ipopt_options(parse_scenario(data), False)["ipopt.mumps_scaling"] == 77
