"""Optional (not in the paper): integral of |Euler-angle rates|^2 dt, to damp body rotation."""

from spacecrawl.planner.costs import integral_sq

NAME = "base_rate"


def term(parts):
    return integral_sq(parts.base_euler.pieces, (1.0, 1.0, 1.0), deriv=1)
