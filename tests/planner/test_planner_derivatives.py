"""planner/derivatives.py: the Jacobian and Hessian assembled from per-sample functions equal
CasADi's own derivatives of the same rows written out as one expression."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from spacecrawl.planner.constraints import arm_reach, dynamics, kinematic_box
from spacecrawl.planner.derivatives import nlp_derivatives
from spacecrawl.planner.formulation import build
from test_planner_common import small_scenario


@pytest.fixture(scope="module")
def problem():
    return build(small_scenario(thrusters=True)).prob


@pytest.mark.slow
def test_dynamics_and_box_are_sampled(problem):
    fams = {s.family for s in problem.sampled}
    assert fams == {dynamics.NAME, kinematic_box.NAME, arm_reach.NAME}  # the reference robot sets min_reach
    rows = sum(len(s.rows) for s in problem.sampled)
    assert rows == sum(n for fam, _, n in problem.g_names if fam in fams)
    for s in problem.sampled:  # every input is a variable of x or a constant
        assert s.index.max() < problem.n_x and (s.index >= -1).all()


@pytest.mark.slow
def test_assembled_derivatives_equal_casadis(problem):
    x, g, f = problem.xvec(), problem.gvec(), problem.objective()
    lam_f, lam_g = ca.SX.sym("lf"), ca.SX.sym("lg", problem.n_g)
    ref_jac = ca.Function("J", [x], [g, ca.jacobian(g, x)])
    ref_hess = ca.Function("H", [x, lam_f, lam_g], [ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), x)[0])])
    d = nlp_derivatives(problem)
    rng = np.random.default_rng(0)
    x0 = problem.complete(np.concatenate(problem.x0) + 0.01 * rng.standard_normal(problem.n_x))
    lg = rng.standard_normal(problem.n_g)
    g_ref, J_ref = (np.array(v) for v in ref_jac(x0))
    g_asm, J_asm = (np.array(v) for v in d["jac_g"](x0, []))
    assert np.allclose(g_asm, g_ref, rtol=1e-12, atol=1e-12)
    assert np.allclose(J_asm, J_ref, rtol=1e-10, atol=1e-10)
    H_ref = np.array(ref_hess(x0, 0.7, lg))
    H_asm = np.array(d["hess_lag"](x0, [], 0.7, lg))
    assert np.abs(H_ref).max() > 0
    assert np.allclose(H_asm, H_ref, rtol=1e-9, atol=1e-9)
    assert np.allclose(np.triu(H_asm), H_asm)  # the upper triangle, as IPOPT reads it


@pytest.mark.slow
def test_box_samples_between_body_knots_build_and_differentiate():
    """box_dt finer than dynamics_dt puts box samples inside a body piece (local time 0.5): one
    function per local time, each with a valid CasADi name, derivatives as written out."""
    sc = small_scenario(thrusters=False)
    sc = dataclasses.replace(sc, disc=dataclasses.replace(sc.disc, box_dt=sc.disc.dynamics_dt / 2))
    prob = build(sc).prob
    box = [s for s in prob.sampled if s.family == kinematic_box.NAME]
    assert len(box) == 2  # local times 0 and 0.5
    x, g = prob.xvec(), prob.gvec()
    rng = np.random.default_rng(1)
    x0 = prob.complete(np.concatenate(prob.x0) + 0.01 * rng.standard_normal(prob.n_x))
    J_ref = np.array(ca.Function("J", [x], [ca.jacobian(g, x)])(x0))
    assert np.allclose(np.array(nlp_derivatives(prob)["jac_g"](x0, [])[1]), J_ref, rtol=1e-10, atol=1e-10)


def test_unlifted_splines_fall_back_to_an_expression_family():
    sc = small_scenario(thrusters=True)
    sc = dataclasses.replace(sc, disc=dataclasses.replace(sc.disc, lift=False))
    prob = build(sc).prob
    # without lifting the EE forces at a knot are spline expressions, not plain variables
    assert dynamics.NAME not in {s.family for s in prob.sampled}
    assert any(fam == dynamics.NAME for fam, _, _ in prob.g_names)


def test_a_variable_read_twice_and_by_two_samples_is_summed():
    """A sample that reads one variable in two inputs, and a variable shared by two samples (a
    spline node at two knots), get the Jacobian and Hessian of the written-out expression."""
    from spacecrawl.planner.nlp import Problem

    prob = Problem()
    x = prob.variable("x", (3,), 0.0)
    z = ca.SX.sym("z", 3)
    fn = ca.Function("f", [z], [ca.vertcat(z[0] * z[1] + ca.sin(z[2]) * z[0], z[1] ** 2 * z[2])])
    prob.constrain_sampled("toy", fn, ca.horzcat(ca.vertcat(x[0], x[0], x[1]), ca.vertcat(x[1], 2.0, x[2])), 0.0, 0.0)
    assert [s.family for s in prob.sampled] == ["toy"]
    d = nlp_derivatives(prob)
    g, xs = prob.gvec(), prob.xvec()
    lam = ca.SX.sym("l", 4)
    x0, l0 = np.array([0.3, -1.2, 0.7]), np.array([0.5, -2.0, 1.5, 0.25])
    J_ref = np.array(ca.Function("J", [xs], [ca.jacobian(g, xs)])(x0))
    H_ref = np.array(ca.Function("H", [xs, lam], [ca.triu(ca.hessian(ca.dot(lam, g), xs)[0])])(x0, l0))
    assert np.allclose(np.array(d["jac_g"](x0, [])[1]), J_ref, atol=1e-12)
    assert np.allclose(np.array(d["hess_lag"](x0, [], 0.0, l0)), H_ref, atol=1e-12)


def test_only_variables_and_numbers_make_a_sampled_family():
    """An input that is a variable times a number, or a sum, is an expression: the family is an
    ordinary one; variables and numbers alone (a variable read twice included) are sampled."""
    from spacecrawl.planner.nlp import Problem

    z = ca.SX.sym("z", 2)
    fn = ca.Function("f", [z], [z[0] * z[1]])
    for second, sampled in (((2.0, "x1"), True), (("x0", "x0"), True), (("2*x1", 1.0), False),
                            (("x0+x1", 1.0), False)):
        prob = Problem()
        x = prob.variable("x", (2,), 0.0)
        named = {"x0": x[0], "x1": x[1], "2*x1": 2 * x[1], "x0+x1": x[0] + x[1]}
        col = ca.vertcat(*[named[v] if isinstance(v, str) else v for v in second])
        prob.constrain_sampled("toy", fn, ca.horzcat(ca.vertcat(x[0], x[1]), col), 0.0, 0.0)
        assert bool(prob.sampled) == sampled, second
        if sampled:
            s = prob.sampled[0]
            assert s.index[0].tolist() == [0, 1]
            assert [int(i) for i in s.index[1]] == [-1 if not isinstance(v, str) else int(v[1]) for v in second]
