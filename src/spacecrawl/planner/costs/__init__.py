"""Cost terms (paper eq. 9 and optional extras). Each exposes `term(parts)` (an SX scalar, or an
nlp.SampledSum) and arrives in the formulation as a (name, weight) pair; integrals use 3-point
Gauss-Legendre quadrature per piece in piece-local time, so they are exact for the cubic splines'
squares up to degree 5."""

from functools import lru_cache

import numpy as np

GAUSS_S = 0.5 + 0.5 * np.array([-np.sqrt(3 / 5), 0.0, np.sqrt(3 / 5)])
GAUSS_W = 0.5 * np.array([5 / 9, 8 / 9, 5 / 9])
PIECE_INPUTS = 17  # a piece's duration as c_a x_a + c_b x_b + c_0 (5), then p0, v0, p1, v1


def integral_sq(pieces, weights, deriv: int = 0):
    """sum over pieces of integral of sum_k w_k x_k(t)^2 dt, as one function of a piece's duration
    and end values at every piece (nlp.SampledSum): differentiated once, not once per piece."""
    import casadi as ca

    from spacecrawl.planner.nlp import SampledSum

    # a piece that is zero, or constant under a derivative, adds nothing
    live = [p for p in pieces if not (p.kind == "zero" or (p.kind == "const" and deriv > 0))]
    fn = _piece_integral(tuple(float(w) for w in np.broadcast_to(np.asarray(weights, float), (3,))), deriv)
    if not live:
        return SampledSum(fn, ca.SX(PIECE_INPUTS, 0))
    durs = ca.vertcat(*[ca.SX(p.dur) for p in live])
    dur_terms = _affine_pairs(durs)
    cols = [ca.vertcat(*terms, ca.SX(p.p0), ca.SX(p.v0), ca.SX(p.p1), ca.SX(p.v1))
            for terms, p in zip(dur_terms, live)]
    return SampledSum(fn, ca.horzcat(*cols))


def _affine_pairs(durs):
    """Each duration (an affine expression of at most two switch times, or a number) as the five
    inputs [x_a, x_b, c_a, c_b, c_0] with duration = c_a x_a + c_b x_b + c_0."""
    import casadi as ca

    syms = ca.symvar(durs)
    if not syms:
        return [(ca.SX(0), ca.SX(0), ca.SX(0), ca.SX(0), durs[k]) for k in range(durs.numel())]
    s = ca.vertcat(*syms)
    J = ca.jacobian(durs, s)
    if ca.depends_on(J, s):
        raise ValueError("a piece duration is not affine in the switch times")
    coef = np.array(ca.Function("coef", [s], [J])(np.zeros(s.numel())))
    c0 = np.array(ca.Function("c0", [s], [durs])(np.zeros(s.numel()))).ravel()
    out = []
    for k in range(durs.numel()):
        nz = np.flatnonzero(coef[k])
        if len(nz) > 2:
            raise ValueError("a piece duration reads more than two switch times")
        xs = [s[j] for j in nz] + [ca.SX(0)] * (2 - len(nz))
        cs = [ca.SX(coef[k, j]) for j in nz] + [ca.SX(0)] * (2 - len(nz))
        out.append((xs[0], xs[1], cs[0], cs[1], ca.SX(c0[k])))
    return out


@lru_cache(maxsize=None)
def _piece_integral(weights: tuple[float, ...], deriv: int):
    """z (PIECE_INPUTS) -> the quadrature of one piece's weighted square."""
    import casadi as ca

    from spacecrawl.planner.splines import hermite

    z = ca.SX.sym("z", PIECE_INPUTS)
    dur = z[2] * z[0] + z[3] * z[1] + z[4]
    p0, v0, p1, v1 = z[5:8], z[8:11], z[11:14], z[14:17]
    w = ca.DM(weights)
    total = ca.SX(0)
    for s, gw in zip(GAUSS_S, GAUSS_W):
        v = hermite(float(s), dur, p0, v0, p1, v1, deriv)
        total += gw * dur * ca.dot(w, v * v)
    return ca.Function(f"piece_integral_{deriv}_{abs(hash(weights)) % 10**8}", [z], [total])
