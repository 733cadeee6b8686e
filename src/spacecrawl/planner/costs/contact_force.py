"""sum_i integral of f_x^2 + f_y^2 + f_z^2 dt, per-axis weights sigma_i1..3 (paper eq. 9, first part).
Minimizing the squared forces also resolves the internal-force redundancy of a closed chain."""

from spacecrawl.planner.costs import integral_sq

NAME = "contact_force"


def term(parts):
    return integral_sq([p for arm in parts.arms for p in arm.force.pieces], parts.costs.force)
