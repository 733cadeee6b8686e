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
  error has built up servo torque). M and h come from MuJoCo at the measured state for all N
  robots at once (control/model_terms.py), J from the batched kinematics.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from spacecrawl.control.diffik import DiffIKController, DiffIKGains, TensorInputs
from spacecrawl.control.interface import Command, RobotState
from spacecrawl.plan.targets import Targets
from spacecrawl.control.model_terms import ModelTerms
from spacecrawl.geometry.tensors import DTYPE, euler_to_matrix, quat_to_matrix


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

    def __init__(self, gains: DiffIKGains | None = None, options: ImpedanceOptions | None = None,
                 device: str | torch.device = "cpu"):
        super().__init__(gains, device)
        self.options = options or ImpedanceOptions()

    def reset(self, sim, plan) -> None:
        super().reset(sim, plan)
        self.kp, self.kd = sim.desc.kp, sim.desc.kd
        self.terms = ModelTerms(sim.model, sim.n, sim.arm_qadr, sim.arm_vadr, sim.zeta,
                                getattr(sim, "n_threads", 1))

    def act(self, state: RobotState, targets: Targets) -> Command:
        b = TensorInputs(state, self.bank.complete(targets), self.device)
        self._solve(b)
        q_d = self.q_des
        qd_d, qdd_d = self._joint_rates(b)
        u = q_d + (self.kd / self.kp) * qd_d if self.options.velocity_reference else q_d
        tau = self._model_torque(state, b, qdd_d)
        return Command(joint_targets=self._joints(u), thrust=self._thrust(b).cpu().numpy(),
                       dock=self._dock(b).cpu().numpy(), joint_torque=tau)

    def _joint_rates(self, b: TensorInputs) -> tuple[torch.Tensor, torch.Tensor]:
        """qdot_d, qddot_d (N, zeta, n): the plan's relative EE motion through the damped pseudo-inverse."""
        o, w, tg = self.options, self.gains.ik, b.tg
        F = dict(dtype=DTYPE, device=self.device)
        W = torch.tensor([w.position] * 3 + [w.orientation] * 3, **F)
        lam2 = o.rate_damping ** 2
        RT = euler_to_matrix(b.plan_euler).transpose(-1, -2)[:, None]  # (N, 1, 3, 3)
        v_b, w_b = b.plan_vel[:, None], b.plan_omega[:, None]
        a_b = torch.as_tensor(tg.base_acc, **F)[:, None]
        ee_vel, ee_acc = torch.as_tensor(tg.ee_vel, **F), torch.as_tensor(tg.ee_acc, **F)
        _, _, J = self.kin.jacobian(self.q_des)  # at the commanded configuration, (N, zeta, 6, n)
        docked = b.docked[..., None]
        pos_w, _ = self.goals
        r = pos_w - b.plan_pos[:, None]
        v_ee = torch.where(docked, 0.0, ee_vel)
        # twist of the EE goal relative to the body, body frame; a free arm's face keeps its
        # body-frame orientation, a docked one is fixed in the world
        v_rel = (RT @ (v_ee - v_b - torch.cross(w_b.expand_as(r), r, dim=-1))[..., None])[..., 0]
        w_rel = torch.where(docked, -(RT @ w_b[..., None])[..., 0], 0.0)
        a_rel = torch.where(docked, 0.0, (RT @ (ee_acc - a_b)[..., None])[..., 0])  # docked: no feed-forward
        Jw = J * W[:, None]
        JT = Jw.transpose(-1, -2)
        H = JT @ Jw + lam2 * self.kin.eye
        rhs = torch.stack([(JT @ (W * torch.cat([v_rel, w_rel], -1))[..., None])[..., 0],
                           (JT @ (W * torch.cat([a_rel, torch.zeros_like(a_rel)], -1))[..., None])[..., 0]], -1)
        sol = torch.linalg.solve(H, rhs)  # (N, zeta, n, 2): rates and accelerations
        return (torch.clamp(sol[..., 0], -o.max_rate, o.max_rate), torch.clamp(sol[..., 1], -o.max_acc, o.max_acc))

    def _model_torque(self, state: RobotState, b: TensorInputs, qdd_d: torch.Tensor) -> np.ndarray:
        """M_aa qddot_d + h(q, qdot) - J^T f_plan for every environment, full model at the measured state."""
        o = self.options
        N, zeta, nj = self.n, self.zeta, self.nj
        tau = torch.zeros((N, zeta, nj), dtype=DTYPE, device=self.device)
        if o.bias or o.inertia:
            bias, M = self.terms.compute(np.asarray(state.base_pos), np.asarray(state.base_quat),
                                         np.asarray(state.base_lin_vel), np.asarray(state.base_ang_vel),
                                         np.asarray(state.joint_pos), np.asarray(state.joint_vel))
            if o.bias:
                tau = tau + torch.as_tensor(bias, dtype=DTYPE, device=self.device).reshape(N, zeta, nj)
            if o.inertia:
                tau = tau + (torch.as_tensor(M, dtype=DTYPE, device=self.device) @ qdd_d[..., None])[..., 0]
        if o.contact_force and b.tg.ee_force is not None:
            # the site Jacobian's translational part at the measured joints, rotated to the world
            _, _, J = self.kin.jacobian(b.joint_pos.reshape(N, zeta, nj))
            R = quat_to_matrix(b.base_quat)[:, None]  # (N, 1, 3, 3)
            f = torch.as_tensor(b.tg.ee_force, dtype=DTYPE, device=self.device)
            f_body = (R.transpose(-1, -2) @ f[..., None])[..., 0]  # (N, zeta, 3)
            push = (J[..., :3, :].transpose(-1, -2) @ f_body[..., None])[..., 0]  # (N, zeta, n)
            tau = tau - torch.where((b.docked & b.contact)[..., None], push, 0.0)
        return tau.reshape(N, -1).cpu().numpy()
