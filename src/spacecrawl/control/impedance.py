"""Differential IK extended with joint impedance control (paper §5.4, second baseline).

Joint torque of every arm joint:

    tau = K (q_d - q) + D (qdot_d - qdot) + M_aa(q) qddot_d + h(q, qdot) - J_i(q)^T f_i,plan

- q_d: the diff-IK joint solution (control/diffik.py).
- qdot_d, qddot_d: the plan's motion mapped to the joints, per arm, by the same weighted damped
  least squares as the IK: the EE velocity (acceleration) relative to the planned body, in the
  body frame, taken from the plan's own samples (differentiated once at reset, smooth), not from
  differencing IK solutions (those jump when a dock engages and chatter where the plan asks an arm
  for more reach than it has). Docked arms: the anchor's motion relative to the moving body, which
  is what makes them push the body along at the planned speed. The J-dot qdot term is left out
  (under 0.1 m/s^2 at the plans' joint rates of < 0.5 rad/s).
- K, D: the joint stiffness and damping, realised by the simulator's joint servos at the physics
  rate (kp = K = 100 N m/rad, kd = D = 10 N m s/rad from the robot config): a 50 Hz zero-order-hold
  torque loop with D = 10 on wrist inertias of ~0.1 kg m^2 would be unstable (D dt / I > 2). The
  servo computes kp (u - q) - kd qdot; sending u = q_d + (D/K) qdot_d makes it exactly
  K (q_d - q) + D (qdot_d - qdot).
- model terms, sent as feed-forward `joint_torque` (held over the control period), from the full
  multibody model at the measured state: the inertia M_aa qddot_d of the free (swing) arms, the
  Coriolis/centrifugal torques h (MuJoCo's `qfrc_bias`; no gravity in orbit), and -J_i^T f_i: the
  torques with which a docked arm in a planned contact phase pushes on the surface so that the
  surface pushes the robot with the plan's contact force f_i (the planner's centroidal dynamics
  m a = sum f_i + thrust count on these forces; without them the arms only push once a tracking
  error has built up servo torque).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from spacecrawl.control.diffik import DiffIKController, DiffIKGains
from spacecrawl.frames import euler_to_matrix, quat_to_matrix
from spacecrawl.control.interface import Command, RobotState, Targets


@dataclass(frozen=True)
class ImpedanceOptions:
    velocity_reference: bool = True  # track qdot_d (the D (qdot_d - qdot) term); False: D (0 - qdot)
    inertia: bool = True  # M(q) qddot_d on the free (swing) arms
    bias: bool = True  # Coriolis/centrifugal torques h(q, qdot)
    contact_force: bool = True  # -J^T f_plan on docked arms in planned contact
    max_rate: float = 2.0  # rad/s, bound on the joint-rate reference
    max_acc: float = 10.0  # rad/s^2, bound on the joint-acceleration reference
    # damping of the pseudo-inverse that maps EE rates to joint rates; stronger than the IK's, because
    # near a stretched-arm singularity a joint-rate reference turns into large dock forces
    rate_damping: float = 0.2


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
        self._jp = np.zeros((3, sim.model.nv))
        self._M = np.zeros((sim.model.nv, sim.model.nv))
        # the plan's EE velocity and acceleration, and the body's acceleration, once
        t = np.asarray(plan.t, float)
        self.plan_t0, self.plan_dt, self.plan_k = float(t[0]), float(t[1] - t[0]), len(t)
        self.ee_vel = np.gradient(np.asarray(plan.ee_pos, float), t, axis=0)
        self.ee_acc = np.gradient(self.ee_vel, t, axis=0)
        acc = getattr(plan, "base_acc", None)
        self.base_acc = np.gradient(np.asarray(plan.base_vel, float), t, axis=0) if acc is None else np.asarray(acc)
        self.last_torque = np.zeros((self.n, self.zeta * self.nj))

    def act(self, state: RobotState, targets: Targets) -> Command:
        self._solve(state, targets)
        q_d = self.q_des.copy()
        qd_d, qdd_d = self._joint_rates(state, targets)
        u = q_d + (self.kd / self.kp) * qd_d if self.options.velocity_reference else q_d
        tau = self._model_torque(state, targets, qdd_d)
        self.last_torque = tau
        return Command(joint_targets=u, thrust=self._thrust(state, targets), dock=self._dock(state, targets),
                       joint_torque=tau)

    def _joint_rates(self, state: RobotState, targets: Targets) -> tuple[np.ndarray, np.ndarray]:
        """qdot_d, qddot_d (N, zeta*n): the plan's relative EE motion through the damped pseudo-inverse."""
        k = int(np.clip(round((targets.t - self.plan_t0) / self.plan_dt), 0, self.plan_k - 1))
        o, w = self.options, self.gains.ik
        W = np.r_[np.full(3, w.position), np.full(3, w.orientation)]
        lam2 = o.rate_damping ** 2
        R_b = euler_to_matrix(targets.base_euler)
        pos_w, _ = self.goals
        qd = np.zeros((self.n, self.zeta * self.nj))
        qdd = np.zeros_like(qd)
        for e in range(self.n):
            RT, v_b, w_b = R_b[e].T, np.asarray(targets.base_vel[e]), np.asarray(targets.base_omega[e])
            a_b = self.base_acc[k]
            self.kin.fk(self.q_des[e])  # Jacobians at the commanded configuration
            docked = np.asarray(state.docked[e], bool)[:, None]  # (zeta, 1)
            r = pos_w[e] - targets.base_pos[e]  # (zeta, 3)
            v_ee = np.where(docked, 0.0, self.ee_vel[k])
            # twist of the EE goal relative to the body, body frame; a free arm's face keeps its
            # body-frame orientation, a docked one is fixed in the world
            v_rel = (v_ee - v_b - np.cross(w_b, r)) @ RT.T
            w_rel = np.where(docked, -RT @ w_b, 0.0)
            a_rel = np.where(docked, 0.0, (self.ee_acc[k] - a_b) @ RT.T)  # docked arms: no feed-forward
            J = np.stack([self.kin._jac(i) for i in range(self.zeta)]) * W[None, :, None]  # (zeta, 6, n)
            JT = np.swapaxes(J, -1, -2)
            H = JT @ J + lam2 * np.eye(self.nj)
            rhs = np.stack([np.einsum("aij,aj->ai", JT, W * np.concatenate([v_rel, w_rel], -1)),
                            np.einsum("aij,aj->ai", JT, W * np.concatenate([a_rel, np.zeros_like(a_rel)], -1))], -1)
            sol = np.linalg.solve(H, rhs)  # (zeta, n, 2): rates and accelerations
            qd[e] = sol[..., 0].ravel()
            qdd[e] = sol[..., 1].ravel()
        return np.clip(qd, -o.max_rate, o.max_rate), np.clip(qdd, -o.max_acc, o.max_acc)

    def _model_torque(self, state: RobotState, targets: Targets, qdd_d: np.ndarray) -> np.ndarray:
        """M_aa qddot_d + h(q, qdot) - J^T f_plan per environment, full model at the measured state."""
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
                tau[e] += self._M[np.ix_(self.arm_vadr, self.arm_vadr)] @ qdd_d[e]
            if o.contact_force and targets.ee_force is not None:
                for i in range(self.zeta):
                    if not (state.docked[e, i] and targets.contact[e, i]):
                        continue
                    mujoco.mj_jacSite(m, d, self._jp, None, self.site_ids[i])
                    cols = self.arm_vadr[i * self.nj:(i + 1) * self.nj]
                    tau[e, i * self.nj:(i + 1) * self.nj] -= self._jp[:, cols].T @ targets.ee_force[e, i]
        return tau
