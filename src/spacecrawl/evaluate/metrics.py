"""Tracking metrics (docs/metrics.md), one definition shared by every controller, time-averaged
from the per-sample errors of plan/errors.py (the training reward's errors too).

Mean tracking error of a body (the base or one EE): the time mean, over the whole maneuver, of the
Euclidean distance between planned and simulated position, in metres. Samples are the control-rate
instants t_0 .. t_K (the initial state included), equally spaced, so the time mean is the sample
mean. Max error is the largest of those distances. The base orientation error is the geodesic
angle between planned and simulated body rotations, time-averaged the same way.
"""

from __future__ import annotations

import numpy as np

from spacecrawl.geometry import euler_to_matrix, quat_to_matrix
from spacecrawl.plan.errors import position_error, rotation_error


def distance_series(planned: np.ndarray, achieved: np.ndarray) -> np.ndarray:
    """(K, ..., 3) x2 -> (K, ...) Euclidean distance per sample."""
    return position_error(planned, achieved)


def orientation_error_series(planned_euler: np.ndarray, achieved_quat: np.ndarray) -> np.ndarray:
    """(K, 3) planned Euler angles, (K, 4) achieved quaternions -> (K,) angle between them, rad."""
    return rotation_error(euler_to_matrix(planned_euler), quat_to_matrix(achieved_quat))


def tracking_errors(arm_names: tuple[str, ...] | list[str], planned_base: np.ndarray, achieved_base: np.ndarray,
                    planned_ee: np.ndarray, achieved_ee: np.ndarray, planned_euler: np.ndarray,
                    achieved_quat: np.ndarray) -> dict[str, dict[str, float] | float]:
    """Per-body mean and max position errors ('base' and each arm) and the mean base orientation error."""
    d_base = distance_series(planned_base, achieved_base)
    d_ee = distance_series(planned_ee, achieved_ee)  # (K, zeta)
    mean = {"base": float(d_base.mean())}
    peak = {"base": float(d_base.max())}
    for i, a in enumerate(arm_names):
        mean[a] = float(d_ee[:, i].mean())
        peak[a] = float(d_ee[:, i].max())
    ang = orientation_error_series(planned_euler, achieved_quat)
    return {"mean_error_m": mean, "max_error_m": peak, "mean_orientation_error_rad": float(ang.mean())}
