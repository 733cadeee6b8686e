"""The robot as the planner sees it: one rigid body of the total mass with a constant inertia
taken at the nominal stance (paper eqs. 3-4), plus each arm's nominal EE position and box.

All quantities come from the MuJoCo model built from the same description, so the planner
and the simulator cannot disagree about masses or geometry.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from spacecrawl.robot.description import RobotDescription
from spacecrawl.robot.model_builder import build_model, nominal_qpos


@dataclass(frozen=True)
class CentroidalModel:
    arm_names: tuple[str, ...]
    mass: float  # kg, whole robot
    inertia: np.ndarray  # (3,3) kg m^2 about the whole-robot CoM, body frame, nominal stance
    com_offset: np.ndarray  # (3,) whole-robot CoM in the body frame at the nominal stance
    nominal_ee: np.ndarray  # (zeta, 3) nominal EE (docking face) positions in the body frame, p_ni
    box_half_size: np.ndarray  # (zeta, 3) kinematic box half sizes xi_i
    mount_pos: np.ndarray  # (zeta, 3) arm base positions in the body frame
    min_reach: np.ndarray  # (zeta,) m, least horizontal EE distance from the arm base (0: none)
    thrust_max: np.ndarray  # (6,) N, order +x, -x, +y, -y, +z, -z
    initial_height: float  # m, body origin above the surface at the nominal stance


def centroidal_model(desc: RobotDescription) -> CentroidalModel:
    model = build_model(desc)
    data = mujoco.MjData(model)
    data.qpos[:] = nominal_qpos(model, desc)
    mujoco.mj_forward(model, data)
    b = model.body("body").id
    R = data.xmat[b].reshape(3, 3)
    p0 = data.xpos[b]
    mass = float(model.body_mass.sum())
    com = data.subtree_com[b].copy()
    inertia = np.zeros((3, 3))
    for i in range(1, model.nbody):
        m = model.body_mass[i]
        if m == 0:
            continue
        Ri = data.ximat[i].reshape(3, 3)
        Ii = Ri @ np.diag(model.body_inertia[i]) @ Ri.T
        r = data.xipos[i] - com
        inertia += Ii + m * (r @ r * np.eye(3) - np.outer(r, r))
    ee = np.array([R.T @ (data.site(f"{a}_ee").xpos - p0) for a in desc.arm_names])
    return CentroidalModel(
        arm_names=desc.arm_names, mass=mass, inertia=R.T @ inertia @ R, com_offset=R.T @ (com - p0),
        nominal_ee=ee, box_half_size=np.array([m.box_half_size for m in desc.mounts]),
        mount_pos=np.array([m.position for m in desc.mounts], float), min_reach=np.array([m.min_reach for m in desc.mounts]),
        thrust_max=np.array(desc.thrust_max), initial_height=desc.initial_height)
