"""Cost terms (paper eq. 9 and optional extras). Each exposes `term(parts) -> SX` and arrives in the
formulation as a (name, weight) pair; integrals use 3-point Gauss-Legendre quadrature per piece
in piece-local time, so they are exact for the cubic splines' squares up to degree 5."""

import numpy as np

GAUSS_S = 0.5 + 0.5 * np.array([-np.sqrt(3 / 5), 0.0, np.sqrt(3 / 5)])
GAUSS_W = 0.5 * np.array([5 / 9, 8 / 9, 5 / 9])


def integral_sq(pieces, weights, deriv: int = 0):
    """sum over pieces of integral of sum_k w_k x_k(t)^2 dt."""
    import casadi as ca
    w = ca.DM(np.asarray(weights, float))
    total = ca.SX(0)
    for p in pieces:
        if p.kind == "zero":
            continue
        for s, gw in zip(GAUSS_S, GAUSS_W):
            v = p.local(float(s), deriv)
            total += gw * p.dur * ca.dot(w, v * v)
    return total
