"""The geometry in CasADi, for the planner's NLP (the conventions and the NumPy variant:
geometry/__init__.py)."""

from __future__ import annotations

from typing import Any

import casadi as ca

from spacecrawl.geometry import euler_entries


def euler_to_matrix(e: Any) -> Any:
    """3x3 rotation R = Rz Ry Rx of a CasADi 3-vector of roll, pitch, yaw."""
    return ca.vertcat(*[ca.horzcat(*row) for row in euler_entries(e[0], e[1], e[2], ca)])
