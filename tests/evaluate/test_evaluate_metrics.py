"""Tracking metrics and rotation helpers against hand-computed answers."""

import numpy as np
import pytest

from spacecrawl.geometry import euler_to_matrix, matrix_to_euler, matrix_to_quat, quat_to_matrix, rotation_vector
from spacecrawl.plan.errors import rotation_error
from spacecrawl.evaluate.metrics import distance_series, orientation_error_series, tracking_errors


def test_distance_series_known_answer():
    planned = np.zeros((4, 3))
    achieved = np.array([[3.0, 4.0, 0.0], [0.0, 0.0, 0.0], [1.0, 2.0, 2.0], [0.0, 0.0, -1.0]])
    np.testing.assert_allclose(distance_series(planned, achieved), [5.0, 0.0, 3.0, 1.0])


def test_tracking_errors_per_body_mean_and_max():
    K = 5
    t = np.arange(K)
    planned_base = np.zeros((K, 3))
    achieved_base = np.stack([0.01 * t, np.zeros(K), np.zeros(K)], -1)  # 0, .01, ..., .04 -> mean .02
    planned_ee = np.zeros((K, 2, 3))
    achieved_ee = np.zeros((K, 2, 3))
    achieved_ee[:, 1, 2] = 0.1  # arm B constantly 10 cm off
    achieved_ee[2, 0] = [0.0, 0.3, 0.4]  # arm A off by 0.5 m at one sample
    euler = np.zeros((K, 3))
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (K, 1))
    out = tracking_errors(("A", "B"), planned_base, achieved_base, planned_ee, achieved_ee, euler, quat)
    assert set(out) == {"mean_error_m", "max_error_m", "mean_orientation_error_rad"}
    assert list(out["mean_error_m"]) == ["base", "A", "B"]
    assert out["mean_error_m"]["base"] == pytest.approx(0.02)
    assert out["max_error_m"]["base"] == pytest.approx(0.04)
    assert out["mean_error_m"]["A"] == pytest.approx(0.1)
    assert out["max_error_m"]["A"] == pytest.approx(0.5)
    assert out["mean_error_m"]["B"] == pytest.approx(0.1)
    assert out["mean_orientation_error_rad"] == pytest.approx(0.0, abs=1e-12)


def test_orientation_error_is_the_rotation_angle():
    # achieved: planned yaw of 0.3 rad, robot yawed by 0.2 -> 0.1 rad error; then a pure 0.05 rad roll
    planned = np.array([[0.0, 0.0, 0.3], [0.05, 0.0, 0.0]])
    achieved = matrix_to_quat(euler_to_matrix(np.array([[0.0, 0.0, 0.2], [0.0, 0.0, 0.0]])))
    np.testing.assert_allclose(orientation_error_series(planned, achieved), [0.1, 0.05], atol=1e-9)


def test_euler_convention_is_rz_ry_rx():
    r, p, y = 0.3, -0.2, 1.1

    def rx(a):
        return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])

    def ry(a):
        return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])

    def rz(a):
        return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])

    R = euler_to_matrix(np.array([r, p, y]))
    np.testing.assert_allclose(R, rz(y) @ ry(p) @ rx(r), atol=1e-12)
    np.testing.assert_allclose(matrix_to_euler(R), [r, p, y], atol=1e-12)


def test_quaternion_and_rotation_vector_round_trips():
    rng = np.random.default_rng(0)
    e = rng.uniform(-1.2, 1.2, (20, 3))
    R = euler_to_matrix(e)
    np.testing.assert_allclose(quat_to_matrix(matrix_to_quat(R)), R, atol=1e-12)
    v = rotation_vector(R)
    np.testing.assert_allclose(np.linalg.norm(v, axis=-1), rotation_error(np.broadcast_to(np.eye(3), R.shape), R), atol=1e-9)
    # near pi the axis still comes out right
    Rpi = euler_to_matrix(np.array([np.pi - 1e-8, 0.0, 0.0]))
    np.testing.assert_allclose(np.abs(rotation_vector(Rpi)), [np.pi - 1e-8, 0, 0], atol=1e-6)


def test_the_reward_and_the_metrics_read_one_error_definition():
    """The training reward's per-step errors (torch, learn/step_accounting.py) and the harness's
    metric series (NumPy, evaluate/metrics.py) give the same numbers on the same states, near pi too."""
    import torch
    from types import SimpleNamespace
    from spacecrawl.learn.step_accounting import tracking
    from spacecrawl.plan.targets import Targets
    from spacecrawl.surface import FlatSurface

    rng = np.random.default_rng(3)
    N, zeta = 6, 4
    e_plan, e_ach = rng.uniform(-1.0, 1.0, (N, 3)), rng.uniform(-1.0, 1.0, (N, 3))
    e_ach[0] = e_plan[0] + [np.pi - 1e-7, 0.0, 0.0]  # a half turn away
    p_plan, p_ach = rng.normal(size=(N, 3)), rng.normal(size=(N, 3))
    ee_plan, ee_ach = rng.normal(size=(N, zeta, 3)), rng.normal(size=(N, zeta, 3))
    ee_quat = matrix_to_quat(euler_to_matrix(rng.uniform(-0.5, 0.5, (N, zeta, 3)) + [np.pi, 0.0, 0.0]))
    T = torch.as_tensor
    st = SimpleNamespace(base_pos=T(p_ach), base_quat=T(matrix_to_quat(euler_to_matrix(e_ach))), ee_pos=T(ee_ach),
                         ee_quat=T(ee_quat))
    target = Targets(base_pos=p_plan, base_vel=np.zeros((N, 3)), ee_pos=ee_plan, contact=np.ones((N, zeta), bool),
                     base_rot=euler_to_matrix(e_plan))
    tr = tracking(st, target, FlatSurface())
    np.testing.assert_allclose(tr.body_err.numpy(), distance_series(p_plan, p_ach), rtol=1e-12)
    np.testing.assert_allclose(tr.ee_err.numpy(), distance_series(ee_plan, ee_ach), rtol=1e-12)
    ang = orientation_error_series(e_plan, matrix_to_quat(euler_to_matrix(e_ach)))
    np.testing.assert_allclose(tr.rot_err.numpy(), ang, atol=1e-7)
    assert ang[0] == pytest.approx(np.pi - 1e-7, abs=1e-6)
    # a pad's error: the angle between its z axis and the flat surface's inward normal (-z)
    z = quat_to_matrix(ee_quat)[..., :, 2]
    np.testing.assert_allclose(tr.ee_rot_err.numpy(), np.arccos(np.clip(-z[..., 2], -1, 1)), atol=1e-9)
