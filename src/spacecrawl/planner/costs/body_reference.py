"""w * sum_k h_k (|d_b(t_k) - d_ref,k|^2 + |phi_b(t_k) - phi_ref,k|^2): the pull of a replan back to
the plan it replans (variables/reference.py; w = 0, so no term, in a plan). Sampled at the body
knots, h_k the knot spacing, so it approximates the integral of the squared deviation."""

import casadi as ca
import numpy as np

NAME = "body_reference"


def term(parts):
    ref = parts.reference
    h = np.diff(parts.knots)
    h = np.concatenate([[h[0] / 2], (h[:-1] + h[1:]) / 2, [h[-1] / 2]])  # trapezoid weights per knot
    total = ca.SX(0)
    for spline, target in ((parts.base_pos, ref.pos), (parts.base_euler, ref.euler)):
        nodes = [pc.p0 for pc in spline.pieces] + [spline.pieces[-1].p1]
        for k, node in enumerate(nodes):
            d = node - target[k, :].T
            total += float(h[k]) * ca.dot(d, d)
    return ref.weight * total
