"""Optional regularizer (not in the paper): integral of |p_i_dot|^2 over the swing phases.

Without it nothing prefers one swing path over another inside the box and clearance limits, so
swings wiggle (measured: a swing EE reversing 0.4 m in 0.3 s) and IPOPT wanders on the flat
directions. A small weight gives direct, smooth swings."""

from spacecrawl.planner.costs import integral_sq

NAME = "swing_velocity"


def term(parts):
    swings = [arm.motion.pieces[i] for arm in parts.arms for idx in arm.swing_pieces for i in idx]
    return integral_sq(swings, (1.0, 1.0, 1.0), deriv=1)
