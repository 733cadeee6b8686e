"""Batched arm kinematics in the body frame, and the damped-least-squares IK that gives the
policy its joint reference (the policy acts as a residual around it).

Pure NumPy, vectorized over (batch, arm): it runs every policy step for hundreds of training
environments at a small fraction of the physics cost. The chain follows robot/model_builder.py
exactly (mount pose, link offsets, hinge axes, pad and docking-face site); tests/test_learn_env.py
checks it against MuJoCo's own forward kinematics.
"""

from __future__ import annotations

import math

import numpy as np

from spacecrawl.robot.description import RobotDescription


def _rot(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations about a fixed unit axis by angle (...)."""
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    return np.stack([
        np.stack([c + x * x * C, x * y * C - z * s, x * z * C + y * s], -1),
        np.stack([y * x * C + z * s, c + y * y * C, y * z * C - x * s], -1),
        np.stack([z * x * C - y * s, z * y * C + x * s, c + z * z * C], -1)], -2)


class ArmKinematics:
    """Forward kinematics, Jacobians and IK of every arm, expressed in the body frame."""

    def __init__(self, desc: RobotDescription):
        self.zeta, self.nj = desc.n_arms, desc.n_joints
        self.mount_pos = np.array([m.position for m in desc.mounts])  # (zeta, 3)
        # same mount orientation as the model builder: yaw about body z, then roll about the arm's x
        self.mount_rot = np.stack([_rot(np.array([0.0, 0.0, 1.0]), np.array(math.radians(m.yaw_deg)))
                                   @ _rot(np.array([1.0, 0.0, 0.0]), np.array(math.radians(m.roll_deg)))
                                   for m in desc.mounts])  # (zeta, 3, 3)
        # Per link: offset from the previous link's origin (previous frame), hinge axis or None.
        self.links = []
        prev_end = np.zeros(3)
        for i, link in enumerate(desc.links):
            offset = np.zeros(3) if i == 0 else prev_end
            axis = None if link.joint is None else np.array(link.joint.axis, float) / np.linalg.norm(link.joint.axis)
            self.links.append((offset, axis))
            prev_end = link.length * np.array(link.direction, float)
        tool = np.array(desc.links[-1].direction, float)
        self.tool = tool / np.linalg.norm(tool)
        self.ee_local = prev_end + desc.pad_length * self.tool  # docking face in the last link's frame
        self.lower = np.array([j.range[0] for j in desc.joints])
        self.upper = np.array([j.range[1] for j in desc.joints])
        self.q_nominal = np.array(desc.nominal_joints, float)

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q (B, zeta, nj) -> EE position (B, zeta, 3), face normal (B, zeta, 3), and for the
        Jacobian every joint's world axis (B, zeta, nj, 3) and origin (B, zeta, nj, 3)."""
        B = q.shape[0]
        R = np.broadcast_to(self.mount_rot, (B, self.zeta, 3, 3)).copy()
        p = np.broadcast_to(self.mount_pos, (B, self.zeta, 3)).copy()
        axes, origins = [], []
        k = 0
        for offset, axis in self.links:
            p = p + R @ offset
            if axis is not None:
                axes.append(R @ axis)
                origins.append(p)
                R = R @ _rot(axis, q[..., k])
                k += 1
        ee = p + R @ self.ee_local
        normal = R @ self.tool
        return ee, normal, np.stack(axes, -2), np.stack(origins, -2)

    def ik(self, q0: np.ndarray, ee_target: np.ndarray, normal_target: np.ndarray, iters: int = 4,
           damping: float = 1e-3, rot_weight: float = 0.3, null_gain: float = 1e-4) -> np.ndarray:
        """Damped least squares from q0 (B, zeta, nj) towards EE position targets (B, zeta, 3) and
        docking-face normals (B, zeta, 3), both in the body frame.

        The roll about the face normal is left free (the pad is round); a weak pull towards the
        nominal joints resolves the remaining redundancy. Warm-started from the previous solution,
        a few iterations per policy step track a moving target.
        """
        q = q0.copy()
        eye = np.eye(self.nj)
        for _ in range(iters):
            ee, n, a, o = self.forward(q)
            e_pos = ee_target - ee
            e_rot = np.cross(n, normal_target)  # rotation taking n onto the target normal
            Jp = np.cross(a, ee[..., None, :] - o)  # (B, zeta, nj, 3)
            Jr = np.cross(a, n[..., None, :])  # d(normal)/dq; pairs with e_rot through n x
            Jr = np.cross(n[..., None, :], Jr)  # angular-rate form: n x dn
            J = np.concatenate([Jp, rot_weight * Jr], -1).swapaxes(-1, -2)  # (B, zeta, 6, nj)
            e = np.concatenate([e_pos, rot_weight * e_rot], -1)
            # Tikhonov form of min |J dq - e|^2 + damping |dq|^2 + null_gain |q + dq - q_nominal|^2
            JtJ = J.swapaxes(-1, -2) @ J + (damping + null_gain) * eye
            rhs = (J.swapaxes(-1, -2) @ e[..., None])[..., 0] + null_gain * (self.q_nominal - q)
            q = np.clip(q + np.linalg.solve(JtJ, rhs[..., None])[..., 0], self.lower, self.upper)
        return q
