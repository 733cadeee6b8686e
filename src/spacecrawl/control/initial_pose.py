"""The robot placed in a plan's pose at some sample, for B robots at once: the tracking harness's
start (B = 1, sample 0) and every training episode's (B = the environments that reset together).

Arms in contact at that sample are solved by IK onto their planned EE positions from the
(perturbed) body pose, so they start docked on the surface; the joint offsets only seed that IK.
Free arms take the IK pose of their planned EE positions relative to the planned body, plus the
offsets. A body offset of up to 0.2 m per axis can stretch a docked stance beyond reach: the offset
is then halved until the docked arms reach their planned anchors (at most 4 times); a robot that
still cannot reach is reported as not placed (`ok` False).
"""

from __future__ import annotations

import numpy as np
import torch

from spacecrawl.geometry import euler_to_matrix, matrix_to_quat
from spacecrawl.robot.kinematics import ArmKinematics
from spacecrawl.surface import Surface
from spacecrawl.geometry.tensors import align

REACH_TOLERANCE = 5e-3  # weighted IK residual above which a docked arm does not reach its anchor
IK_ITERATIONS = 100  # at most, from the nominal stance
# rad: the solve stops once no joint moves more than this in an iteration (~25 iterations on case1-x,
# where the result differs from 100 full iterations by < 1e-15 rad)
IK_STEP_TOLERANCE = 1e-13


def initial_poses(kin: ArmKinematics, q_nominal_full: np.ndarray, arm_qadr: np.ndarray, surface: Surface,
                  base_pos: np.ndarray, base_euler: np.ndarray, ee_pos: np.ndarray, contact: np.ndarray,
                  base_offset: np.ndarray, joint_offset: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """qpos (B, nq), docked (B, zeta), ok (B,) and the docked arms' IK residuals (B, zeta).

    base_pos, base_euler (B, 3), ee_pos (B, zeta, 3), contact (B, zeta): the plan at the start
    sample; base_offset (B, 3) and joint_offset (B, zeta*n): the run's perturbation.
    q_nominal_full: the model's nominal qpos (nq,), arm_qadr: the arm joints' qpos addresses.
    """
    B, zeta, nj = len(base_pos), kin.zeta, kin.nj
    T = kin.tensor
    R0 = euler_to_matrix(np.asarray(base_euler, float))  # (B, 3, 3)
    p_plan = np.asarray(base_pos, float)
    face_body = kin.forward(kin.q_nominal[None])[1]  # (1, zeta, 3, 3)
    rot_w = T(R0)[:, None] @ face_body  # (B, zeta, 3, 3)
    if not surface.is_flat():
        n = T(surface.normals(ee_pos[..., 0], ee_pos[..., 1]))
        rot_w = align(rot_w[..., :, 2], -n) @ rot_w
    rot_b = T(R0).transpose(-1, -2)[:, None] @ rot_w
    docked = np.asarray(contact, bool)
    q_nom = kin.q_nominal.expand(B, -1, -1)
    dq = T(joint_offset).reshape(B, zeta, nj)

    def solve(base: np.ndarray, seed: torch.Tensor) -> tuple[torch.Tensor, np.ndarray]:
        pos_b = np.einsum("bji,baj->bai", R0, np.asarray(ee_pos, float) - base[:, None])  # R0^T (p - base)
        q, res = kin.solve(seed, T(pos_b), rot_b, iterations=IK_ITERATIONS, step_tol=IK_STEP_TOLERANCE)
        return q, res.cpu().numpy()

    q_free = solve(p_plan, q_nom)[0] + dq
    offset = np.array(base_offset, float)
    q_dock, res = solve(p_plan + offset, q_nom + dq)
    for _ in range(4):
        short = np.any(docked & (res > REACH_TOLERANCE), axis=1)
        if not short.any():
            break
        offset[short] *= 0.5
        q_try, res_try = solve(p_plan + offset, q_nom + dq)
        q_dock = torch.where(T(short)[:, None, None] > 0, q_try, q_dock)
        res = np.where(short[:, None], res_try, res)
    ok = ~np.any(docked & (res > REACH_TOLERANCE), axis=1)
    q = torch.where(T(docked)[..., None] > 0, q_dock, q_free).reshape(B, -1).cpu().numpy()
    qpos = np.repeat(np.asarray(q_nominal_full, float)[None], B, 0)
    qpos[:, 0:3] = p_plan + offset
    qpos[:, 3:7] = matrix_to_quat(R0)
    qpos[:, arm_qadr] = q
    return qpos, docked, ok, np.where(docked, res, 0.0)
