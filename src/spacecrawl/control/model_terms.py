"""Multibody model terms at a measured state, for N robots at once: the arm joints' Coriolis /
centrifugal torques (MuJoCo's `qfrc_bias`; no gravity in orbit) and the arms' blocks of the
joint-space inertia matrix.

The controller keeps its own `mujoco.batch` copy of the simulator's model (constraints and sensors
disabled: neither enters these terms; without the sensors a call costs 7.7 instead of 9.4 ms at
1024 robots, bit-identical terms), writes the measured state into it and runs MuJoCo's forward
kinematics and velocity stage on the C thread pool: no Python loop over environments, and the
same numbers a per-robot `mj_fwdPosition` + `mj_fwdVelocity` + `mj_fullM` gives.
"""

from __future__ import annotations

import copy

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from spacecrawl.geometry import quat_to_matrix


class ModelTerms:
    def __init__(self, model: mujoco.MjModel, n_envs: int, arm_qadr: np.ndarray, arm_vadr: np.ndarray,
                 n_arms: int, n_threads: int = 1):
        self.model = _copy_without_constraints(model)
        self.n, self.zeta = n_envs, n_arms
        self.nj = len(arm_vadr) // n_arms
        self.batch = mjbatch.Batch(self.model, nsim=n_envs, nthread=max(1, n_threads))
        self._qpos, self._qvel = self.batch.bind("qpos"), self.batch.bind("qvel")
        self._bias, self._M = self.batch.bind("qfrc_bias"), self.batch.bind("M")
        self.arm_qadr, self.arm_vadr = np.asarray(arm_qadr), np.asarray(arm_vadr)
        root = model.joint("root")
        self.root_q, self.root_v = int(model.jnt_qposadr[root.id]), int(model.jnt_dofadr[root.id])
        # CSR (lower triangle) addresses of each arm's (nj, nj) block, for one fancy-index per call
        m = self.model
        addr = {}
        for i in range(m.nv):
            for k in range(m.M_rownnz[i]):
                addr[(i, int(m.M_colind[m.M_rowadr[i] + k]))] = int(m.M_rowadr[i] + k)
        vadr = self.arm_vadr.reshape(n_arms, self.nj)
        self._block = np.array([[[addr[(max(r, c), min(r, c))] for c in row] for r in row] for row in vadr])

    def compute(self, base_pos: np.ndarray, base_quat: np.ndarray, base_lin_vel: np.ndarray,
                base_ang_vel: np.ndarray, joint_pos: np.ndarray, joint_vel: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
        """bias (N, zeta*nj) and arm inertia blocks (N, zeta, nj, nj) at the given state (world-frame
        angular velocity; MuJoCo's free joint takes it in the body frame)."""
        q, v = self._qpos, self._qvel
        q[:, self.root_q:self.root_q + 3] = base_pos
        q[:, self.root_q + 3:self.root_q + 7] = base_quat
        q[:, self.arm_qadr] = joint_pos
        R = quat_to_matrix(base_quat)
        v[:, self.root_v:self.root_v + 3] = base_lin_vel
        v[:, self.root_v + 3:self.root_v + 6] = np.einsum("nji,nj->ni", R, base_ang_vel)
        v[:, self.arm_vadr] = joint_vel
        self.batch.forward(stage=mujoco.mjtStage.mjSTAGE_VEL.value)
        return self._bias[:, self.arm_vadr], self._M[:, self._block]


def _copy_without_constraints(model: mujoco.MjModel) -> mujoco.MjModel:
    m = copy.deepcopy(model)
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_CONSTRAINT.value | mujoco.mjtDisableBit.mjDSBL_SENSOR.value
    return m
