"""Batched arm kinematics in the body frame (PyTorch): forward kinematics, Jacobians and DLS IK.

Every arm hangs off the body, so an EE's pose relative to the body depends only on its own
joints. The chain is read from the compiled MuJoCo model itself (body offsets and orientations,
hinge axes and anchors, the docking-face site), so the controllers and the simulator cannot
disagree about the kinematics; tests/test_robot_kinematics.py checks it against MuJoCo's own
forward kinematics and Jacobians.

Shapes: joints q (B, zeta, nj); everything is batched over B (environments) and zeta (arms) at
once, on any torch device. The one home of arm kinematics: the baselines, the residual's base, the
tracking harness's initial pose and the learned controllers' references all use it.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
import torch

from spacecrawl.geometry import quat_to_matrix
from spacecrawl.robot.description import RobotDescription
from spacecrawl.geometry.tensors import DTYPE, rotation_vector

@dataclass(frozen=True)
class IKWeights:
    """Task weights and damping of the DLS step  dq = (J^T W J + lambda^2 I)^-1 J^T W e."""

    position: float = 1.0  # on EE position error (per m)
    # On EE orientation error (per rad): 0.3 makes 1 rad of tilt cost like 0.3 m of position error,
    # so a swing arm trades a little face tilt for position when both cannot be met. For a docked
    # arm both are met exactly (6 joints, 6 constraints), so this weight only shapes the path there.
    orientation: float = 0.3
    # lambda: keeps the step bounded near singular configurations. 0.05 (rather than a less biased 0.02)
    # because plans put EEs at the edge of the reach (case1-x: hind and front arms stretched straight),
    # where 0.02 let the arms flip branch and strike their own arm bases.
    damping: float = 0.05
    # mu: pull towards the nominal joints, added to the damping as mu^2 ||q + dq - q_nominal||^2. Far from
    # singularities it moves the converged pose by < 1 mm; at one (a hind arm stretched straight at the
    # back of its box) it keeps the arm on the nominal elbow branch instead of letting it flip through.
    posture: float = 0.01
    max_step: float = 0.2  # rad, largest joint change in one iteration (trust region)


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class ArmKinematics:
    """Forward kinematics, Jacobians and DLS IK of every arm of one robot, in the body frame."""

    def __init__(self, model: mujoco.MjModel, desc: RobotDescription, device: str | torch.device = "cpu"):
        self.desc, self.device = desc, torch.device(device)
        self.zeta, self.nj = desc.n_arms, desc.n_joints
        f = dict(dtype=DTYPE, device=self.device)
        # Per arm, the chain of bodies from the first link to the pad (the same structure for every arm).
        chains = []
        for a in desc.arm_names:
            bid = model.site(f"{a}_ee").bodyid[0]
            chain = []
            while model.body_parentid[bid] != model.body("body").id:
                chain.append(int(bid))
                bid = model.body_parentid[bid]
            chain.append(int(bid))
            chains.append(chain[::-1])
        n_bodies = len(chains[0])
        self.body_pos = torch.tensor(np.array([[model.body_pos[b] for b in c] for c in chains]), **f)
        self.body_rot = torch.tensor(np.array([[quat_to_matrix(model.body_quat[b]) for b in c] for c in chains]), **f)
        # which body of the chain each hinge belongs to, its axis and anchor (body frame)
        self.joint_body, axes, anchors = [], [], []
        jid = [[model.joint(f"{a}_{j.name}").id for j in desc.joints] for a in desc.arm_names]
        for i in range(self.nj):
            b = int(model.jnt_bodyid[jid[0][i]])
            self.joint_body.append(chains[0].index(b))
            axes.append(model.jnt_axis[jid[0][i]])
            anchors.append(model.jnt_pos[jid[0][i]])
        for row, c in zip(jid, chains):  # every arm has the same chain shape
            if [c.index(int(model.jnt_bodyid[j])) for j in row] != self.joint_body:
                raise ValueError("arms of one robot must share their chain structure")
        self.axes = torch.tensor(np.array(axes), **f)
        # Rodrigues about each fixed unit axis: R(q) = I + sin q K + (1 - cos q) K^2
        units = [np.asarray(a, float) / np.linalg.norm(a) for a in axes]
        self._K = torch.tensor(np.array([skew(u) for u in units]), **f)
        self._K2 = self._K @ self._K
        self.anchors = torch.tensor(np.array(anchors), **f)
        self.n_bodies = n_bodies
        site = model.site(f"{desc.arm_names[0]}_ee")
        self.site_pos = torch.tensor(model.site_pos[site.id], **f)
        self.site_rot = torch.tensor(quat_to_matrix(model.site_quat[site.id]), **f)
        self.lower = torch.tensor([[model.jnt_range[j, 0] for j in row] for row in jid], **f)  # (zeta, nj)
        self.upper = torch.tensor([[model.jnt_range[j, 1] for j in row] for row in jid], **f)
        self.q_nominal = torch.tensor(np.asarray(desc.nominal_joints, float), **f).expand(self.zeta, -1).clone()
        self.eye = torch.eye(self.nj, **f)
        # Fast path for chains like the UR5's: hinges about body-frame coordinate axes through the
        # body origins. A hinge then only mixes two columns of the rotation (a few elementwise ops
        # instead of a 3x3 matrix product, which costs ~20x more per element in batched torch).
        self._coord_axes = []
        for a, anchor in zip(units, anchors):
            k = int(np.argmax(np.abs(a)))
            if abs(abs(a[k]) - 1.0) > 1e-12 or np.any(np.asarray(anchor) != 0.0):
                self._coord_axes = None
                break
            self._coord_axes.append((k, float(np.sign(a[k]))))
        eye3 = torch.eye(3, **f)
        self._rot_identity = [bool(torch.allclose(self.body_rot[:, b], eye3, atol=0.0, rtol=0.0))
                              for b in range(n_bodies)]
        self._offset_axes = {b: [m for m in range(3) if bool(torch.any(self.body_pos[:, b, m] != 0.0))]
                             for b in range(n_bodies)}
        self._offset_axes[None] = [m for m in range(3) if float(self.site_pos[m]) != 0.0]
        self._site_identity = bool(torch.allclose(self.site_rot, eye3, atol=0.0, rtol=0.0))

    def tensor(self, a) -> torch.Tensor:
        return torch.as_tensor(a, dtype=DTYPE, device=self.device)

    def forward(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """q (B, zeta, nj) -> docking-face position (B, zeta, 3) and rotation (B, zeta, 3, 3), and each
        hinge's axis (B, zeta, nj, 3) and anchor (B, zeta, nj, 3), all in the body frame."""
        if self._coord_axes is not None:
            return self._forward_coordinate_axes(q)
        B = q.shape[0]
        R = self.body_rot[:, 0].expand(B, -1, -1, -1)
        p = self.body_pos[:, 0].expand(B, -1, -1)
        axes, anchors = [], []
        j = 0
        for b in range(self.n_bodies):
            if b > 0:
                p = p + (R @ self.body_pos[:, b, :, None])[..., 0]
                R = R @ self.body_rot[:, b]
            while j < self.nj and self.joint_body[j] == b:
                # a hinge turns the body about its axis through the anchor (MuJoCo's convention)
                anchor = p + (R @ self.anchors[j])
                axis = R @ self.axes[j]
                qj = q[..., j, None, None]
                R = R + R @ (torch.sin(qj) * self._K[j] + (1.0 - torch.cos(qj)) * self._K2[j])
                p = anchor - (R @ self.anchors[j])
                axes.append(axis)
                anchors.append(anchor)
                j += 1
        ee = p + R @ self.site_pos
        return ee, R @ self.site_rot, torch.stack(axes, -2), torch.stack(anchors, -2)

    def _forward_coordinate_axes(self, q: torch.Tensor):
        """`forward` for hinges about coordinate axes through the body origins, on rotation columns."""
        B = q.shape[0]
        qj = q.permute(2, 0, 1).contiguous()  # (nj, B, zeta): each joint's angles contiguous
        sin, cos = torch.sin(qj)[..., None], torch.cos(qj)[..., None]
        shape = (B, self.zeta, 3)

        def rotate(cols, C):  # cols @ C for a constant per-arm rotation C (zeta, 3, 3)
            return [cols[0] * C[:, 0, k, None] + cols[1] * C[:, 1, k, None] + cols[2] * C[:, 2, k, None]
                    for k in range(3)]

        def move(p, cols, b):  # p + R @ offset of body b (the site for b = None); only the axes it has
            offset = self.site_pos.expand(self.zeta, 3) if b is None else self.body_pos[:, b]
            for m in self._offset_axes[b]:
                p = p + cols[m] * offset[:, m, None]
            return p

        cols = [self.body_rot[:, 0, :, k].expand(shape).contiguous() for k in range(3)]
        p = self.body_pos[:, 0].expand(shape).contiguous()
        axes, origins = [], []
        j = 0
        for b in range(self.n_bodies):
            if b > 0:
                p = move(p, cols, b)
                if not self._rot_identity[b]:
                    cols = rotate(cols, self.body_rot[:, b])
            while j < self.nj and self.joint_body[j] == b:
                k, sign = self._coord_axes[j]
                axes.append(cols[k] if sign > 0 else -cols[k])
                origins.append(p)
                i, l = (k + 1) % 3, (k + 2) % 3  # R Rot_k(q): columns i, l turn, column k stays
                s, c = (sin[j] if sign > 0 else -sin[j]), cos[j]
                cols[i], cols[l] = c * cols[i] + s * cols[l], c * cols[l] - s * cols[i]
                j += 1
        ee = move(p, cols, None)
        R = torch.stack(cols, -1)
        if not self._site_identity:
            R = R @ self.site_rot
        return ee, R, torch.stack(axes, -2), torch.stack(origins, -2)

    def jacobian(self, q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """EE position (B, zeta, 3), rotation (B, zeta, 3, 3) and the geometric Jacobian (B, zeta, 6, nj):
        rows 0-2 the face's linear, 3-5 its angular velocity per joint rate (body frame)."""
        ee, R, axes, anchors = self.forward(q)
        jp = torch.cross(axes, ee[..., None, :] - anchors, dim=-1)
        return ee, R, torch.cat([jp, axes], -1).transpose(-1, -2)

    def solve(self, q0: torch.Tensor, pos: torch.Tensor, rot: torch.Tensor, iterations: int = 3,
              weights: IKWeights = IKWeights(), tol: float = 1e-7,
              step_tol: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
        """DLS iterations from q0 (B, zeta, nj) towards EE poses pos (B, zeta, 3), rot (B, zeta, 3, 3).

        Each step: dq = argmin |W (J dq - e)|^2 + lambda^2 |dq|^2 + mu^2 |q + dq - q_nominal|^2.
        A robot whose arms have all converged (weighted error < tol) stops iterating, as a robot
        solved alone would. Long solves (more than 10 iterations, e.g. placing robots at a start)
        also stop once no joint moves by step_tol any more (0: run them all).

        Returns (q, residual) with residual (B, zeta) the weighted pose error norm left per arm.
        """
        w = self.tensor([weights.position] * 3 + [weights.orientation] * 3)
        lam2, mu2 = weights.damping ** 2, weights.posture ** 2
        q = torch.clamp(q0, self.lower, self.upper)
        active = torch.ones(q.shape[0], dtype=torch.bool, device=q.device)
        long = iterations > 10  # the early-exit checks wait for the device: not on the per-step path
        for _ in range(iterations):
            p, R, J = self.jacobian(q)
            err = torch.cat([pos - p, rotation_vector(rot @ R.transpose(-1, -2))], -1) * w
            active = active & (torch.linalg.norm(err, dim=-1).amax(-1) >= tol)
            if long and not bool(active.any()):
                break  # every robot converged
            Jw = J * w[:, None]
            JT = Jw.transpose(-1, -2)
            H = JT @ Jw + (lam2 + mu2) * self.eye
            rhs = (JT @ err[..., None])[..., 0] - mu2 * (q - self.q_nominal)
            dq = torch.linalg.solve(H, rhs)
            big = dq.abs().amax(-1, keepdim=True)
            dq = dq * torch.clamp(weights.max_step / big.clamp_min(1e-12), max=1.0)
            q_new = torch.where(active[:, None, None], torch.clamp(q + dq, self.lower, self.upper), q)
            if long and step_tol > 0.0 and float((q_new - q).abs().max()) < step_tol:
                q = q_new
                break  # a fixed point: the remaining iterations would not move any joint
            q = q_new
        p, R = self.forward(q)[:2]
        err = torch.cat([pos - p, rotation_vector(rot @ R.transpose(-1, -2))], -1) * w
        return q, torch.linalg.norm(err, dim=-1)

    def face_ik(self, q0: torch.Tensor, ee_target: torch.Tensor, normal_target: torch.Tensor, iters: int = 4,
                damping: float = 1e-3, rot_weight: float = 0.3, null_gain: float = 1e-4) -> torch.Tensor:
        """Damped least squares from q0 (B, zeta, nj) towards EE positions (B, zeta, 3) and docking-face
        normals (B, zeta, 3), body frame: the IK reference of the learned controllers on synthetic targets.

        The roll about the face normal is left free (the pad is round); a weak pull towards the
        nominal joints resolves the remaining redundancy. Warm-started from the previous solution,
        a few iterations per policy step track a moving target.
        """
        q = q0.clone()
        for _ in range(iters):
            ee, R, a, o = self.forward(q)
            n = R[..., :, 2]  # the face normal: the docking site's z axis
            e_pos = ee_target - ee
            e_rot = torch.cross(n, normal_target, dim=-1)  # rotation taking n onto the target normal
            Jp = torch.cross(a, ee[..., None, :] - o, dim=-1)  # (B, zeta, nj, 3)
            Jr = torch.cross(a, n[..., None, :].expand_as(a), dim=-1)  # d(normal)/dq
            Jr = torch.cross(n[..., None, :].expand_as(Jr), Jr, dim=-1)  # angular-rate form: n x dn
            J = torch.cat([Jp, rot_weight * Jr], -1).transpose(-1, -2)  # (B, zeta, 6, nj)
            e = torch.cat([e_pos, rot_weight * e_rot], -1)
            # Tikhonov form of min |J dq - e|^2 + damping |dq|^2 + null_gain |q + dq - q_nominal|^2
            JtJ = J.transpose(-1, -2) @ J + (damping + null_gain) * self.eye
            rhs = (J.transpose(-1, -2) @ e[..., None])[..., 0] + null_gain * (self.q_nominal - q)
            q = torch.clamp(q + torch.linalg.solve(JtJ, rhs), self.lower, self.upper)
        return q


class NumpyArmKinematics:
    """The same kinematics on NumPy arrays, for the learning code whose math is NumPy:
    `forward(q)` -> EE position, face normal, joint axes and origins; `ik` = `ArmKinematics.face_ik`."""

    def __init__(self, desc: RobotDescription, model: mujoco.MjModel | None = None):
        from spacecrawl.robot.model_builder import build_model

        self.torch = ArmKinematics(model if model is not None else build_model(desc), desc)
        self.zeta, self.nj = self.torch.zeta, self.torch.nj
        self.q_nominal = self.torch.q_nominal[0].numpy().copy()
        self.lower, self.upper = self.torch.lower[0].numpy().copy(), self.torch.upper[0].numpy().copy()

    def forward(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """q (B, zeta, nj) -> EE position (B, zeta, 3), face normal (B, zeta, 3), joint axes and
        origins (B, zeta, nj, 3), body frame."""
        ee, R, a, o = self.torch.forward(self.torch.tensor(q))
        return ee.numpy(), R[..., :, 2].numpy(), a.numpy(), o.numpy()

    def ik(self, q0: np.ndarray, ee_target: np.ndarray, normal_target: np.ndarray, **kw) -> np.ndarray:
        t = self.torch.tensor
        return self.torch.face_ik(t(q0), t(ee_target), t(normal_target), **kw).numpy()
