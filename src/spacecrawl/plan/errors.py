"""Tracking error against the plan, one definition (docs/metrics.md) for the harness's metrics
(evaluate/metrics.py time-averages NumPy series) and the training reward (learn/step_accounting.py,
torch tensors per step): the Euclidean distance of positions, the geodesic angle between rotations,
and the angle between a pad's axis and the surface's inward normal.

Every function takes NumPy arrays or torch tensors (on any device) and returns the same kind;
torch is imported only when a tensor is given, so the CLI's import stays free of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _torch(x) -> bool:
    return type(x).__module__.startswith("torch")


def position_error(planned, achieved):
    """(..., 3) x2 -> (...,) Euclidean distance, m."""
    if _torch(achieved):
        import torch

        return torch.linalg.norm(achieved - planned, dim=-1)
    planned, achieved = np.asarray(planned, float), np.asarray(achieved, float)
    if planned.shape != achieved.shape:
        raise ValueError(f"planned {planned.shape} and achieved {achieved.shape} series differ in shape")
    return np.linalg.norm(achieved - planned, axis=-1)


def _angle_of_cos(cos):
    if _torch(cos):
        import torch

        return torch.arccos(torch.clamp(cos, -1.0, 1.0))
    return np.arccos(np.clip(cos, -1.0, 1.0))


def rotation_error(planned_R, achieved_R):
    """(..., 3, 3) x2 -> (...,) geodesic angle between the rotations, rad in [0, pi]."""
    tr = (planned_R * achieved_R).sum((-2, -1))  # trace(planned^T achieved), without the product
    return _angle_of_cos(0.5 * (tr - 1.0))


def normal_error(pad_axis, inward_normal):
    """(..., 3) x2 unit vectors -> (...,) angle between a pad's z axis and the surface's inward
    normal (-n), rad: 0 when the pad faces the surface square."""
    return _angle_of_cos((pad_axis * inward_normal).sum(-1))


@dataclass
class StepErrors:
    """The errors of N robots at one step (torch tensors in training, NumPy in the harness)."""

    body_err: object  # (N,) m
    rot_err: object  # (N,) rad
    ee_err: object  # (N, zeta) m
    ee_rot_err: object  # (N, zeta) rad


def step_errors(base_pos, base_R, ee_pos, ee_R, target, surface) -> StepErrors:
    """The errors of a state (base position (N, 3) and rotation (N, 3, 3), EE positions (N, zeta, 3)
    and rotations (N, zeta, 3, 3)) against `target` (plan/targets.py Targets, same kind)."""
    want = -surface.normals(target.ee_pos[..., 0], target.ee_pos[..., 1])
    return StepErrors(body_err=position_error(target.base_pos, base_pos),
                      rot_err=rotation_error(target.base_rot, base_R),
                      ee_err=position_error(target.ee_pos, ee_pos),
                      ee_rot_err=normal_error(ee_R[..., :, 2], want))
