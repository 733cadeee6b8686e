"""Optional fuel term: integral of |u|^2 dt on the body-frame thrust."""

from spacecrawl.planner.costs import integral_sq

NAME = "thrust"


def term(parts):
    return integral_sq(parts.thrust.pieces, (1.0, 1.0, 1.0))
