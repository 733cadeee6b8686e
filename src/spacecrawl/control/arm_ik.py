"""Arm kinematics in the body frame and a damped-least-squares (DLS) inverse kinematics solver.

Every arm hangs off the body, so its EE pose relative to the body depends only on its own joints.
We evaluate it on a private MjData of the simulator's own model with the free base held at the
origin (body frame == world frame there), so the controllers and the simulator can never disagree
about the kinematics. Shared by the diff-IK and impedance baselines and by the tracking harness
(to put the robot in the plan's initial pose).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from spacecrawl.frames import rotation_vector
from spacecrawl.robot.description import RobotDescription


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


class ArmKinematics:
    """Forward kinematics, Jacobians and DLS IK of every arm of one robot, in the body frame."""

    def __init__(self, model: mujoco.MjModel, desc: RobotDescription):
        self.model, self.desc = model, desc
        self.data = mujoco.MjData(model)
        self.zeta, self.nj = desc.n_arms, desc.n_joints
        jid = [[model.joint(f"{a}_{j.name}").id for j in desc.joints] for a in desc.arm_names]
        self.qadr = np.array([[model.jnt_qposadr[i] for i in row] for row in jid])  # (zeta, n)
        self.vadr = np.array([[model.jnt_dofadr[i] for i in row] for row in jid])
        self.lo = np.array([[model.jnt_range[i, 0] for i in row] for row in jid]).ravel()
        self.hi = np.array([[model.jnt_range[i, 1] for i in row] for row in jid]).ravel()
        self.site_ids = np.array([model.site(f"{a}_ee").id for a in desc.arm_names])
        root = model.joint("root")
        self.data.qpos[:] = model.qpos0
        a = model.jnt_qposadr[root.id]
        self.data.qpos[a:a + 7] = [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
        self._jp, self._jr = np.zeros((3, model.nv)), np.zeros((3, model.nv))
        self.q_nominal = np.tile(np.asarray(desc.nominal_joints, float), self.zeta)

    def _set(self, q: np.ndarray) -> None:
        self.data.qpos[self.qadr.ravel()] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_comPos(self.model, self.data)  # the Jacobians need cdof / subtree CoMs

    def fk(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(zeta*n,) joints -> EE positions (zeta, 3) and orientations (zeta, 3, 3), body frame."""
        self._set(q)
        return (self.data.site_xpos[self.site_ids].copy(),
                self.data.site_xmat[self.site_ids].reshape(-1, 3, 3).copy())

    def _jac(self, arm: int) -> np.ndarray:
        mujoco.mj_jacSite(self.model, self.data, self._jp, self._jr, int(self.site_ids[arm]))
        cols = self.vadr[arm]
        return np.vstack([self._jp[:, cols], self._jr[:, cols]])  # (6, n)

    def solve(self, q0: np.ndarray, pos: np.ndarray, rot: np.ndarray, iterations: int = 3,
              weights: IKWeights = IKWeights(), tol: float = 1e-7) -> tuple[np.ndarray, np.ndarray]:
        """DLS iterations from q0 towards EE poses (pos (zeta,3), rot (zeta,3,3), body frame).

        Each step: dq = argmin |W (J dq - e)|^2 + lambda^2 |dq|^2 + mu^2 |q + dq - q_nominal|^2.

        Returns (q, residual) with residual (zeta,) the weighted pose error norm left per arm.
        """
        q = np.clip(np.array(q0, float), self.lo, self.hi)
        w = np.r_[np.full(3, weights.position), np.full(3, weights.orientation)]
        lam2, mu2 = weights.damping ** 2, weights.posture ** 2
        res = np.zeros(self.zeta)
        for _ in range(iterations):
            p, R = self.fk(q)
            err = np.concatenate([pos - p, rotation_vector(rot @ np.swapaxes(R, -1, -2))], axis=-1) * w
            res = np.linalg.norm(err, axis=-1)
            if res.max() < tol:
                break
            # the arms are independent chains: one batched solve for all of them
            J = np.stack([self._jac(i) for i in range(self.zeta)]) * w[None, :, None]  # (zeta, 6, n)
            JT = np.swapaxes(J, -1, -2)
            H = JT @ J + (lam2 + mu2) * np.eye(self.nj)
            rhs = np.einsum("aij,aj->ai", JT, err) - mu2 * (q - self.q_nominal).reshape(self.zeta, self.nj)
            dq = np.linalg.solve(H, rhs[..., None])[..., 0]
            big = np.abs(dq).max(axis=-1, keepdims=True)
            dq *= np.minimum(1.0, weights.max_step / np.maximum(big, 1e-12))
            q = np.clip(q + dq.ravel(), self.lo, self.hi)
        else:
            p, R = self.fk(q)
            err = np.concatenate([pos - p, rotation_vector(rot @ np.swapaxes(R, -1, -2))], axis=-1) * w
            res = np.linalg.norm(err, axis=-1)
        return q, res
