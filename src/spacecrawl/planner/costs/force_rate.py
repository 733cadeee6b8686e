"""Optional regularizer (not in the paper): integral of |f_i_dot|^2 over the contact phases.

Short contact phases otherwise get force spikes that rise and fall within one 0.3 s piece; the
body spline (knots every 0.1 s, acceleration linear between them) cannot follow those, and the
dynamics residual between the knots grows (measured: 11-14 % of the peak torque on an 8 s test
problem). Smoother forces keep the sampled dynamics honest between the samples."""

from spacecrawl.planner.costs import integral_sq

NAME = "force_rate"


def term(parts):
    return integral_sq([p for arm in parts.arms for p in arm.force.pieces], (1.0, 1.0, 1.0), deriv=1)
