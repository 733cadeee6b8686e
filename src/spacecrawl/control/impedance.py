"""Differential IK extended with joint impedance control (paper §5.4, second baseline).

Joint torque of every arm joint:

    tau = K (q_d - q) + D (qdot_d - qdot) + h(q, qdot) - J_i(q)^T f_i,plan

- q_d: the diff-IK joint solution (control/diffik.py); qdot_d its finite-difference rate over one
  control period (the diff-IK baseline asks for zero joint velocity, which is what makes it lag).
- K, D: the joint stiffness and damping. They are realised by the simulator's joint servos at the
  physics rate (kp = K = 100 N m/rad, kd = D = 10 N m s/rad from the robot config), because a 50 Hz
  zero-order-hold torque loop with D = 10 on wrist inertias of ~0.1 kg m^2 would be unstable
  (D dt / I > 2). The servo computes kp (u - q) - kd qdot; sending the target u = q_d + (D/K) qdot_d
  makes that exactly K (q_d - q) + D (qdot_d - qdot).
- model terms, sent as feed-forward `joint_torque` (held over the control period):
  h: Coriolis/centrifugal joint torques of the full multibody model at the measured state (MuJoCo's
  `qfrc_bias`; there is no gravity in orbit), and -J_i^T f_i: the torques with which a docked arm in
  a planned contact phase pushes on the surface so that the surface pushes the robot with the plan's
  contact force f_i (the planner's centroidal dynamics m a = sum f_i + thrust assume these forces;
  without them the arms only push once a tracking error has built up the servo torque).
  The inertia term M(q) qddot_d is left out: at the plans' joint accelerations (< 0.1 rad/s^2 on
  ~0.5 kg m^2) it is below 0.05 N m, while twice differencing 50 Hz IK solutions would inject noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from spacecrawl.control.diffik import DiffIKController, DiffIKGains
from spacecrawl.control.frames import quat_to_matrix
from spacecrawl.control.interface import Command, RobotState, Targets


@dataclass(frozen=True)
class ImpedanceOptions:
    velocity_reference: bool = True  # track qdot_d (the D (qdot_d - qdot) term); False: D (0 - qdot)
    contact_force: bool = True  # -J^T f_plan on docked arms in planned contact
    bias: bool = True  # Coriolis/centrifugal torques h(q, qdot)
    contact_force_scale: float = 1.0  # fraction of the planned contact force to feed forward
    max_rate: float = 2.0  # rad/s, bound on the joint-rate reference (IK jumps are not motions)
    inertia: bool = True  # M(q) qddot_d on the free (swing) arms
    max_acc: float = 20.0  # rad/s^2, bound on the joint-acceleration reference


class ImpedanceController(DiffIKController):
    name = "impedance"

    def __init__(self, gains: DiffIKGains | None = None, options: ImpedanceOptions | None = None):
        super().__init__(gains)
        self.options = options or ImpedanceOptions()

    def reset(self, sim, plan) -> None:
        super().reset(sim, plan)
        self.model = sim.model
        self.data = mujoco.MjData(sim.model)
        self.kp, self.kd = sim.desc.kp, sim.desc.kd
        self.arm_qadr, self.arm_vadr = np.asarray(sim.arm_qadr), np.asarray(sim.arm_vadr)
        root = sim.model.joint("root")
        self.root_q, self.root_v = int(sim.model.jnt_qposadr[root.id]), int(sim.model.jnt_dofadr[root.id])
        self.site_ids = [sim.model.site(f"{a}_ee").id for a in sim.desc.arm_names]
        self.q_prev: np.ndarray | None = None
        self._prev_docked = sim.docked.copy()
        self._jp, self._jr = np.zeros((3, sim.model.nv)), np.zeros((3, sim.model.nv))
        self._M = np.zeros((sim.model.nv, sim.model.nv))
        self.qd_prev: np.ndarray | None = None
        self.last_torque = np.zeros((self.n, self.zeta * self.nj))

    def act(self, state: RobotState, targets: Targets) -> Command:
        self._solve(state, targets)
        q_d = self.q_des.copy()
        qd_d = np.zeros_like(q_d) if self.q_prev is None else (q_d - self.q_prev) / self.dt
        # An arm whose dock just engaged or opened switched its IK goal (plan -> anchor): that jump is
        # not a motion to track, so its rate reference is zero for this step.
        switched = np.repeat(self._prev_docked != state.docked, self.nj, axis=1)
        qd_d[switched] = 0.0
        np.clip(qd_d, -self.options.max_rate, self.options.max_rate, out=qd_d)
        qdd_d = np.zeros_like(q_d) if self.qd_prev is None else (qd_d - self.qd_prev) / self.dt
        qdd_d[switched] = 0.0
        np.clip(qdd_d, -self.options.max_acc, self.options.max_acc, out=qdd_d)
        self.q_prev, self.qd_prev, self._prev_docked = q_d, qd_d, state.docked.copy()
        u = q_d + (self.kd / self.kp) * qd_d if self.options.velocity_reference else q_d
        tau = self._model_torque(state, targets, qdd_d)
        self.last_torque = tau
        return Command(joint_targets=u, thrust=self._thrust(state, targets),
                       dock=self._dock(state, targets), joint_torque=tau)

    def _model_torque(self, state: RobotState, targets: Targets, qdd_d: np.ndarray) -> np.ndarray:
        """M qddot_d + h(q, qdot) - J^T f_plan per environment, from the full model at the measured state."""
        m, d, o = self.model, self.data, self.options
        tau = np.zeros((self.n, self.zeta * self.nj))
        for e in range(self.n):
            d.qpos[self.root_q:self.root_q + 3] = state.base_pos[e]
            d.qpos[self.root_q + 3:self.root_q + 7] = state.base_quat[e]
            d.qpos[self.arm_qadr] = state.joint_pos[e]
            R = quat_to_matrix(state.base_quat[e])
            d.qvel[self.root_v:self.root_v + 3] = state.base_lin_vel[e]
            d.qvel[self.root_v + 3:self.root_v + 6] = R.T @ state.base_ang_vel[e]  # MuJoCo: body-frame rate
            d.qvel[self.arm_vadr] = state.joint_vel[e]
            mujoco.mj_fwdPosition(m, d)
            mujoco.mj_fwdVelocity(m, d)
            if o.bias:
                tau[e] += d.qfrc_bias[self.arm_vadr]
            if o.inertia:
                mujoco.mj_fullM(m, d, self._M)
                free = ~np.repeat(state.docked[e], self.nj)  # docked arms are held: no motion of theirs to drive
                Maa = self._M[np.ix_(self.arm_vadr, self.arm_vadr)]
                tau[e] += Maa @ np.where(free, qdd_d[e], 0.0)
            if o.contact_force and targets.ee_force is not None:
                for i in range(self.zeta):
                    if not (state.docked[e, i] and targets.contact[e, i]):
                        continue
                    mujoco.mj_jacSite(m, d, self._jp, None, self.site_ids[i])
                    cols = self.arm_vadr[i * self.nj:(i + 1) * self.nj]
                    tau[e, i * self.nj:(i + 1) * self.nj] -= o.contact_force_scale * (
                        self._jp[:, cols].T @ targets.ee_force[e, i])
        return tau
