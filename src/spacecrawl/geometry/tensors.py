"""The geometry in PyTorch, batched over '...', on any device (the conventions and the NumPy
variant: geometry/__init__.py). The batched controllers and the training environment run on them.
"""

from __future__ import annotations

import numpy as np
import torch

from spacecrawl.geometry import euler_entries, quat_entries

DTYPE = torch.float64  # the controllers' math: float64, so that batched and per-robot runs agree to 1e-12


def euler_to_matrix(e: torch.Tensor) -> torch.Tensor:
    """(..., 3) roll, pitch, yaw -> (..., 3, 3) R = Rz Ry Rx."""
    return _stack(euler_entries(e[..., 0], e[..., 1], e[..., 2], torch))


def quat_to_matrix(q: torch.Tensor) -> torch.Tensor:
    """(..., 4) w, x, y, z -> (..., 3, 3)."""
    q = q / torch.linalg.norm(q, dim=-1, keepdim=True)
    return _stack(quat_entries(q[..., 0], q[..., 1], q[..., 2], q[..., 3]))


def _stack(rows: list[list]) -> torch.Tensor:
    return torch.stack([torch.stack(r, -1) for r in rows], -2)


def quat_multiply(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Hamilton product a * b of (..., 4) w, x, y, z quaternions (the rotation b, then a)."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                        aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], -1)


def skew(v: torch.Tensor) -> torch.Tensor:
    """(..., 3) -> (..., 3, 3) cross-product matrix."""
    z = torch.zeros_like(v[..., 0])
    return torch.stack([torch.stack([z, -v[..., 2], v[..., 1]], -1),
                        torch.stack([v[..., 2], z, -v[..., 0]], -1),
                        torch.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def align(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """(..., 3) unit a, b -> (..., 3, 3) the smallest rotation taking a onto b (Rodrigues)."""
    v = torch.cross(a, b, dim=-1)
    c = (a * b).sum(-1)
    K = skew(v)
    eye = torch.eye(3, dtype=a.dtype, device=a.device)
    opposite = c < -1.0 + 1e-9
    R = eye + K + K @ K / torch.where(opposite, torch.ones_like(c), 1.0 + c)[..., None, None]
    # opposite: rotate pi about an axis normal to a
    other = torch.where((a[..., :1].abs() < 0.9), torch.tensor([1.0, 0.0, 0.0], dtype=a.dtype, device=a.device),
                        torch.tensor([0.0, 1.0, 0.0], dtype=a.dtype, device=a.device))
    axis = torch.cross(a, other, dim=-1)
    axis = axis / torch.linalg.norm(axis, dim=-1, keepdim=True)
    flip = 2.0 * axis[..., :, None] * axis[..., None, :] - eye
    return torch.where(opposite[..., None, None], flip, R)


def rotation_vector(R: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 3) axis * angle (log map), angle in [0, pi]; as frames.rotation_vector."""
    cos = torch.clamp(0.5 * (R[..., 0, 0] + R[..., 1, 1] + R[..., 2, 2] - 1.0), -1.0, 1.0)
    angle = torch.arccos(cos)
    v = 0.5 * torch.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    s = torch.sin(angle)
    ok = s > 1e-9
    scale = torch.where(ok, angle / torch.where(ok, s, torch.ones_like(s)), torch.ones_like(s))
    out = v * scale[..., None]
    near_pi = (angle > np.pi - 1e-6)[..., None]
    if not bool(near_pi.any()):  # the common case: skip the axis search (a host sync on a GPU)
        return out
    # near pi the skew part vanishes: the axis is the largest column of (R + I) / 2
    B = 0.5 * (R + torch.eye(3, dtype=R.dtype, device=R.device))
    col = torch.argmax(torch.diagonal(B, dim1=-2, dim2=-1), -1)
    axis = torch.gather(B, -1, col[..., None, None].expand(*col.shape, 3, 1))[..., 0]
    axis = axis / torch.linalg.norm(axis, dim=-1, keepdim=True).clamp_min(1e-12)
    return torch.where(near_pi, axis * angle[..., None], out)


def rotation_from_vector(v: torch.Tensor) -> torch.Tensor:
    """(..., 3) axis * angle -> (..., 3, 3) rotation (exp map); as frames.rotation_from_vector."""
    a = torch.linalg.norm(v, dim=-1)
    K = skew(v)
    small = a < 1e-12
    a_safe = torch.where(small, torch.ones_like(a), a)
    c1 = torch.where(small, torch.ones_like(a), torch.sin(a_safe) / a_safe)[..., None, None]
    c2 = torch.where(small, torch.zeros_like(a), (1.0 - torch.cos(a_safe)) / a_safe ** 2)[..., None, None]
    eye = torch.eye(3, dtype=v.dtype, device=v.device)
    return eye + c1 * K + c2 * (K @ K)
