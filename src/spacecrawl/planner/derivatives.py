"""The NLP's derivative functions for IPOPT: objective gradient, constraint Jacobian and the upper
triangle of the Lagrangian's Hessian, in the signatures nlpsol takes (grad_f, jac_g, hess_lag).

Each part is differentiated on its own and the parts are summed (Hessian) or stacked (Jacobian):
  - the objective's constant part (_objective_hessian) once, numerically;
  - the rest of the objective and each expression family by CasADi over its SX graph. One graph
    colouring per part is cheaper than nlpsol's over the whole Lagrangian, whose densest part
    (the objective) sets the number of sweeps over every family's graph: crawl-3m's set-up
    7.9 -> 3.7 s;
  - a sampled family (nlp.Problem.constrain_sampled: one function of a few plain variables at many
    samples) on its function, once: the per-sample Jacobian and Hessian are mapped over the
    samples and scattered into the global sparsity. Differentiating its SX graph instead costs
    time and memory proportional to the samples (case1-x's dynamics: 0.7M Hessian nodes, about
    40 % of the set-up before).
The values are those of CasADi's derivatives of the whole problem (tests/test_planner_derivatives.py).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from spacecrawl.planner.nlp import Problem, Sampled

NAMES = {"grad_f": "nlp_grad_f", "jac_g": "nlp_jac_g", "hess_lag": "nlp_hess_l"}


def nlp_derivatives(prob: Problem) -> dict[str, Any]:
    """grad_f, jac_g and hess_lag of `prob`, for nlpsol's options of the same names."""
    x, f, g = prob.xvec(), prob.objective(), prob.gvec()
    X, P = ca.MX.sym("x", prob.n_x), ca.MX.sym("p", 0)
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", prob.n_g)
    p = ca.SX.sym("p", 0)
    grad_f = ca.Function(NAMES["grad_f"], [x, p], [f, ca.gradient(f, x)], ["x", "p"], ["f", "grad_f_x"])
    H = lam_f * _objective_hessian(prob, X)
    gs, Js, order = [], [], []
    sampled = {s.first: s for s in prob.sampled}
    families: dict[str, list[int]] = {}  # expression families: their rows, wherever they lie
    for fam, first, n in prob.g_names:
        if first in sampled:
            s = sampled[first]
            g_s, J_s, H_s = _sampled_terms(s, X, lam_g[s.rows.tolist()], prob.n_x)
            gs.append(g_s)
            Js.append(J_s)
            H = H + H_s
            order.append(s.rows)
        else:
            families.setdefault(fam, []).extend(range(first, first + n))
    for fam, rows in families.items():
        r = g[rows]
        mu = ca.SX.sym("mu", len(rows))
        J = ca.jacobian(r, x)
        gs_e, J_e = ca.Function(f"{fam}_jac", [x], [r, J])(X)
        gs.append(gs_e)
        Js.append(J_e)
        # a linear family (a Jacobian free of x: continuity, gait order, bounds) has no Hessian;
        # asking is 3 ms where building its empty Hessian took 0.4 s on crawl-3m's continuity rows
        Hf = ca.triu(ca.hessian(ca.dot(mu, r), x)[0]) if ca.depends_on(J, x) else None
        if Hf is not None and Hf.nnz():
            H = H + ca.Function(f"{fam}_hess", [x, mu], [Hf])(X, lam_g[rows])
        order.append(np.asarray(rows))
    back = np.argsort(np.concatenate(order)).tolist() if order else []  # to the problem's row order
    g_all = ca.vertcat(*gs)[back] if gs else ca.MX(0, 1)
    J_all = ca.vertcat(*Js)[back, :] if Js else ca.MX(0, prob.n_x)
    jac_g = ca.Function(NAMES["jac_g"], [X, P], [g_all, J_all], ["x", "p"], ["g", "jac_g_x"])
    hess = ca.Function(NAMES["hess_lag"], [X, P, lam_f, lam_g], [H], ["x", "p", "lam_f", "lam_g"],
                       ["triu_hess_gamma_x_x"])
    return {"grad_f": grad_f, "jac_g": jac_g, "hess_lag": hess}


def _sampled_terms(fam: Sampled, X: Any, lam: Any, n_x: int) -> tuple[Any, Any, Any]:
    """(rows, Jacobian rows, Hessian upper triangle) of one sampled family, as MX of X and of the
    family's multipliers lam (sample-major, like its rows)."""
    Z = _gathered(fam, X, n_x)
    rows, J_all = _sampled_values_jacobian(fam, Z, n_x)
    return rows, J_all, _sampled_hessian(fam, Z, lam, n_x)


def _sampled_values_jacobian(fam: Sampled, Z: Any, n_x: int) -> tuple[Any, Any]:
    """(rows, Jacobian rows in x's columns) of a sampled family at inputs Z, sample-major."""
    fn, index = fam.fn, fam.index
    K, n_in = index.shape
    n_out = fn.size1_out(0)
    z = ca.SX.sym("z", n_in)
    r = fn(z)
    J = ca.jacobian(r, z)
    jr, jc = (np.asarray(v, int) for v in J.sparsity().get_triplet())
    value_jac = ca.Function(f"{fam.family}_value_jac", [z], [ca.vertcat(r, *J.nonzeros())])
    vj = value_jac.map(K)(Z)  # (n_out + nnz J, K)
    rows = ca.vec(vj[:n_out, :])
    # Jacobian: sample k's entry (i, j) is row k * n_out + i, column index[k, j]; constants drop out
    cols = index[:, jc].T  # (nnz J, K)
    keep = np.flatnonzero(cols.ravel(order="F") >= 0)
    g_rows = (np.arange(K)[None, :] * n_out + jr[:, None]).ravel(order="F")[keep]
    return rows, _scatter(ca.vec(vj[n_out:, :])[keep.tolist()], g_rows, cols.ravel(order="F")[keep], (K * n_out, n_x))


def _gathered(fam: Sampled, X: Any, n_x: int) -> Any:
    """The samples' inputs (n_in, K) as MX: x gathered by index, constants appended after x."""
    K, n_in = fam.index.shape
    const_at = np.flatnonzero(fam.index.ravel() < 0)
    gather = fam.index.ravel().copy()
    gather[const_at] = n_x + np.arange(len(const_at))
    return ca.reshape(ca.vertcat(X, ca.DM(fam.const.ravel()[const_at]))[gather.tolist()], n_in, K)


def _sampled_hessian(fam: Sampled, Z: Any, lam: Any, n_x: int) -> Any:
    """The upper triangle, in x's order, of sum_k lam_k' fn(z_k) for a sampled family at inputs Z
    (lam: its multipliers, sample-major, or a cost term's weight per sample)."""
    fn, index = fam.fn, fam.index
    K, n_in = index.shape
    n_out = fn.size1_out(0)
    z, mu = ca.SX.sym("z", n_in), ca.SX.sym("mu", n_out)
    Hs = ca.triu(ca.hessian(ca.dot(mu, fn(z)), z)[0])
    hr, hc = (np.asarray(v, int) for v in Hs.sparsity().get_triplet())
    hess = ca.Function(f"{fam.family}_hess", [z, mu], [ca.vertcat(*Hs.nonzeros())])
    a, b = index[:, hr].T, index[:, hc].T
    keep = np.flatnonzero(((a >= 0) & (b >= 0)).ravel(order="F"))
    a, b = a.ravel(order="F")[keep], b.ravel(order="F")[keep]
    # a local off-diagonal entry (both of its triangles) onto one variable's diagonal counts twice
    twice = (np.tile(hr != hc, K)[keep]) & (a == b)
    hv = ca.vec(hess.map(K)(Z, ca.reshape(lam, n_out, K)))[keep.tolist()]
    return _scatter(hv, np.minimum(a, b), np.maximum(a, b), (n_x, n_x), np.where(twice, 2.0, 1.0))


def _objective_hessian(prob: Problem, X: Any) -> Any:
    """The upper triangle of the objective's Hessian. Of a sampled cost term (nlp.SampledSum), the
    samples are grouped by which of their inputs are variables; a group whose Hessian in those
    inputs reads none of them (a quadrature of squares over pieces of fixed duration: the body's
    velocity and rate terms) is a constant, evaluated here once (the variables at 0). The rest
    is differentiated over its SX graph (case1-x: the body terms' Hessians were 0.28 of 0.42 s)."""
    x = prob.xvec()
    rest, constant = ca.SX(0), ca.DM(prob.n_x, prob.n_x)
    for i, (_, w, e) in enumerate(prob.costs):
        if i not in prob.sampled_costs:
            rest += w * e
            continue
        fam, inputs = prob.sampled_costs[i]
        z = ca.SX.sym("z", fam.index.shape[1])
        Hz = ca.hessian(fam.fn(z), z)[0]
        masks, group = np.unique(fam.index >= 0, axis=0, return_inverse=True)
        for g, mask in enumerate(masks):
            at = np.flatnonzero(group.ravel() == g)
            v = np.flatnonzero(mask).tolist()
            if ca.depends_on(Hz[v, v], z[v]):
                rest += w * ca.sum2(fam.fn.map(len(at))(inputs[:, at.tolist()]))
            else:
                part = Sampled(fam.family, -1, fam.fn, fam.index[at], fam.const[at])
                constant += w * _sampled_hessian(part, _gathered(part, ca.DM.zeros(prob.n_x), prob.n_x),
                                                 ca.DM.ones(len(at)), prob.n_x)
    return ca.Function("objective_hess", [x], [ca.triu(ca.hessian(rest, x)[0])])(X) + constant


def _scatter(values: Any, rows: np.ndarray, cols: np.ndarray, shape: tuple[int, int],
             weights: np.ndarray | None = None) -> Any:
    """The sparse matrix (MX, or DM for numeric values) with entries weights * values at (rows,
    cols), duplicates summed (a variable that two inputs of a sample read, or a node that two
    samples read)."""
    sp, nz_of = ca.Sparsity.triplet(shape[0], shape[1], rows.tolist(), cols.tolist(), True)
    w = np.ones(len(rows)) if weights is None else weights
    add = ca.DM(ca.Sparsity.triplet(sp.nnz(), len(rows), list(nz_of), list(range(len(rows)))), w)
    return (ca.DM if isinstance(values, ca.DM) else ca.MX)(sp, ca.mtimes(add, values))
