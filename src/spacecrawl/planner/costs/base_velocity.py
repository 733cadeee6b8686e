"""integral of sigma_4 x_dot^2 + sigma_5 y_dot^2 + sigma_6 z_dot^2 dt (paper eq. 9, second part)."""

from spacecrawl.planner.costs import integral_sq

NAME = "base_velocity"


def term(parts):
    return integral_sq(parts.base_pos.pieces, parts.costs.base_vel, deriv=1)
