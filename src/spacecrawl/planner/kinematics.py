"""Euler-angle rates shared by the formulation (CasADi) and the checker (NumPy); the rotation
matrices themselves are in geometry/.

R = Rz(yaw) Ry(pitch) Rx(roll) maps body to target frame; e = (roll, pitch, yaw).
omega (target frame) = E(e) e_dot and omega_dot = E(e) e_ddot + E_dot(e, e_dot) e_dot.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np


def _omega_parts(e, ed, edd, lib):
    _, p, y = e[..., 0], e[..., 1], e[..., 2]
    rd, pd, yd = ed[..., 0], ed[..., 1], ed[..., 2]
    cp, sp, cy, sy = lib.cos(p), lib.sin(p), lib.cos(y), lib.sin(y)
    w = [cy * cp * rd - sy * pd, sy * cp * rd + cy * pd, -sp * rd + yd]
    if edd is None:
        return w, None
    rdd, pdd, ydd = edd[..., 0], edd[..., 1], edd[..., 2]
    wd = [cy * cp * rdd - sy * pdd + (-sy * yd * cp - cy * sp * pd) * rd - cy * yd * pd,
          sy * cp * rdd + cy * pdd + (cy * yd * cp - sy * sp * pd) * rd - sy * yd * pd,
          -sp * rdd + ydd - cp * pd * rd]
    return w, wd


def omega_casadi(e: Any, ed: Any, edd: Any) -> tuple[Any, Any]:
    w, wd = _omega_parts(_idx(e), _idx(ed), _idx(edd), ca)
    return ca.vertcat(*w), ca.vertcat(*wd)


class _idx:
    """Let CasADi column vectors be indexed as e[..., k] like NumPy arrays."""

    def __init__(self, v):
        self.v = v

    def __getitem__(self, k):
        return self.v[k[1]]


def omega_np(e: np.ndarray, ed: np.ndarray, edd: np.ndarray | None = None):
    w, wd = _omega_parts(e, ed, edd, np)
    return np.stack(w, -1), (None if wd is None else np.stack(wd, -1))
