"""Geometry, one home for every layer: rotations, their log and exp maps, and quaternions.

Three variants of the same formulas, one per number type:
- here: NumPy, batched over '...' (planner checks, simulator, metrics);
- geometry/tensors.py: PyTorch, batched over '...', on any device (controllers, training);
- geometry/symbolic.py: CasADi, for the planner's NLP.
The Euler and quaternion matrices are written once (`euler_entries`, `quat_entries`) and stacked
by each variant. tests/core/test_geometry.py checks that the variants agree, near pi included.
Surface normals are the surface's (surface.py `Surface.normals`).

Conventions (those of the plan file): Euler angles e = (roll, pitch, yaw) with R = Rz(yaw) Ry(pitch) Rx(roll)
mapping body to target frame; quaternions are (w, x, y, z) as MuJoCo stores them.
"""

from __future__ import annotations

import numpy as np


def euler_entries(r, p, y, lib) -> list[list]:
    """The rows of R = Rz(y) Ry(p) Rx(r) from roll, pitch, yaw of any number type whose math
    library `lib` has cos and sin (numpy, torch, casadi)."""
    cr, sr, cp, sp, cy, sy = lib.cos(r), lib.sin(r), lib.cos(p), lib.sin(p), lib.cos(y), lib.sin(y)
    return [[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr]]


def quat_entries(w, x, y, z) -> list[list]:
    """The rows of the rotation of a unit quaternion (w, x, y, z), any number type."""
    return [[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]]


def _stack(rows: list[list]) -> np.ndarray:
    return np.stack([np.stack(r, -1) for r in rows], -2)


def euler_to_matrix(e: np.ndarray) -> np.ndarray:
    """(..., 3) roll, pitch, yaw -> (..., 3, 3) R = Rz Ry Rx."""
    e = np.asarray(e, float)
    return _stack(euler_entries(e[..., 0], e[..., 1], e[..., 2], np))


def matrix_to_euler(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 3) roll, pitch, yaw of R = Rz Ry Rx (pitch in [-pi/2, pi/2])."""
    R = np.asarray(R, float)
    pitch = np.arcsin(np.clip(-R[..., 2, 0], -1.0, 1.0))
    roll = np.arctan2(R[..., 2, 1], R[..., 2, 2])
    yaw = np.arctan2(R[..., 1, 0], R[..., 0, 0])
    return np.stack([roll, pitch, yaw], -1)


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) w, x, y, z -> (..., 3, 3)."""
    q = np.asarray(q, float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return _stack(quat_entries(q[..., 0], q[..., 1], q[..., 2], q[..., 3]))


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 4) w, x, y, z with w >= 0 (Shepperd's method, stable for every rotation),
    vectorized: each matrix takes the branch of its largest of (trace, R00, R11, R22)."""
    R = np.asarray(R, float)
    m = R.reshape(-1, 3, 3)
    m00, m11, m22 = m[:, 0, 0], m[:, 1, 1], m[:, 2, 2]
    tr = m00 + m11 + m22
    branch = np.argmax(np.stack([tr, m00, m11, m22], -1), -1)
    d21, d02, d10 = m[:, 2, 1] - m[:, 1, 2], m[:, 0, 2] - m[:, 2, 0], m[:, 1, 0] - m[:, 0, 1]
    s01, s02, s12 = m[:, 0, 1] + m[:, 1, 0], m[:, 0, 2] + m[:, 2, 0], m[:, 1, 2] + m[:, 2, 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        s0 = 2.0 * np.sqrt(np.maximum(1.0 + tr, 0.0))
        s1 = 2.0 * np.sqrt(np.maximum(1.0 + m00 - m11 - m22, 0.0))
        s2 = 2.0 * np.sqrt(np.maximum(1.0 + m11 - m00 - m22, 0.0))
        s3 = 2.0 * np.sqrt(np.maximum(1.0 + m22 - m00 - m11, 0.0))
        q = np.select([branch[:, None] == i for i in range(4)], [
            np.stack([0.25 * s0, d21 / s0, d02 / s0, d10 / s0], -1),
            np.stack([d21 / s1, 0.25 * s1, s01 / s1, s02 / s1], -1),
            np.stack([d02 / s2, s01 / s2, 0.25 * s2, s12 / s2], -1),
            np.stack([d10 / s3, s02 / s3, s12 / s3, 0.25 * s3], -1)])
    q *= np.where(q[:, :1] < 0, -1.0, 1.0)
    return q.reshape(R.shape[:-2] + (4,))


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 3) axis * angle (log map), angle in [0, pi]."""
    R = np.asarray(R, float)
    cos = np.clip(0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0), -1.0, 1.0)
    angle = np.arccos(cos)
    v = 0.5 * np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    s = np.sin(angle)
    # angle/sin(angle) -> 1 as angle -> 0; near pi the skew part vanishes and the axis comes from R + I
    scale = np.where(s > 1e-9, angle / np.where(s > 1e-9, s, 1.0), 1.0)
    out = v * scale[..., None]
    near_pi = angle > np.pi - 1e-6
    if np.any(near_pi):
        B = (R[near_pi] + np.eye(3)) / 2.0
        axis = B[np.arange(len(B)), :, np.argmax(np.diagonal(B, axis1=-2, axis2=-1), -1)]
        axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
        out[near_pi] = axis * angle[near_pi][..., None]
    return out


def align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3,) unit a, b -> the smallest rotation taking a onto b (Rodrigues)."""
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1.0 + 1e-9:  # opposite: rotate pi about any axis normal to a
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def rotation_from_vector(v: np.ndarray) -> np.ndarray:
    """(3,) axis * angle -> (3, 3) rotation (exp map, Rodrigues)."""
    v = np.asarray(v, float)
    a = float(np.linalg.norm(v))
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    if a < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + np.sin(a) / a * K + (1.0 - np.cos(a)) / a**2 * K @ K
