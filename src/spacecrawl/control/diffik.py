"""Differential inverse kinematics whole-body controller (paper §5.4, first baseline).

The body has no actuator of its own besides the thrusters: it is moved by the docked arms. So the
whole-body problem is posed per arm in the *planned* body frame:

- a docked arm must hold its EE where the dock holds it (its anchor, the pose captured when it
  docked) while the body sits at the planned pose: its 6 joints are the DLS solution of that 6-D
  relative pose. Position-servoing the joints there makes the closed chains push the body onto
  its planned pose (the joint servos' stiffness kp=100, damping kd=10 are what moves the body).
  A newly docked arm's body reference moves from the measured to the planned body over
  `dock_blend` (1) s, so that it takes over the body's tracking error gradually;
- a free (swing) arm must put its EE at the planned world position with the docking face pointing
  into the surface (the nominal-stance face orientation, tilted onto the surface normal under the
  target). It is posed relative to the *measured* body pose, so a body tracking error does not
  displace the touchdown point.

Each 50 Hz step takes `iterations` DLS steps (weights: `arm_ik.IKWeights`) warm-started from the
previous solution, which tracks the converged IK solution of slowly moving targets. Targets are
joint positions for the PD servos. Thrust: the plan's feed-forward body-frame thrust plus base
position/velocity feedback (`thrust_kp`, `thrust_kd`; set both to 0 for feed-forward only). Dock commands follow the plan's contact flags: release at each swing
start, engage from each contact start once the EE has reached its touchdown point (control/docking.py).

Batched: one controller drives N robots, each at its own plan (`Targets.plan_id`), time and dock
state, in PyTorch tensors (float64, on `device`); nothing loops over environments or arms.
`reset_envs` restarts some of them (a training episode's end).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from spacecrawl.control.docking import DockGate, DockGateOptions
from spacecrawl.control.interface import Command, RobotState
from spacecrawl.plan.targets import Targets
from spacecrawl.plan.bank import PlanBank
from spacecrawl.robot.kinematics import ArmKinematics, IKWeights
from spacecrawl.geometry.tensors import (DTYPE, align, euler_to_matrix, quat_to_matrix, rotation_from_vector,
                                     rotation_vector)


@dataclass(frozen=True)
class DiffIKGains:
    ik: IKWeights = field(default_factory=IKWeights)
    iterations: int = 3  # DLS iterations per control step (warm started: they keep converging across steps)
    # Base feedback through the thrusters, on top of the plan's feed-forward thrust: the only feedback
    # on the body while no arm is docked (case2's approach), and extra help while docked. 100 N/m and
    # 300 N s/m damp a 250 kg body about critically (2 sqrt(100 * 250) = 316); the 20 N lateral
    # thrusters saturate beyond ~0.2 m of error. 0, 0: feed-forward only.
    thrust_kp: float = 100.0
    thrust_kd: float = 300.0
    # s over which a newly docked arm's body reference moves from the measured body to the planned one:
    # at touchdown the body lags the plan by centimetres, and imposing that at once through a nearly
    # stretched arm jerks the joints and spikes the dock force (first case1-x plan, diffik: peak 249 N
    # without, 118 N with 0.5 s; the final case1-xy plan broke a dock with 0.5 s, none with 1 s)
    dock_blend: float = 1.0
    hover: float = 0.003  # m, least height of a free EE's goal above the surface (see ee_goals)
    # lower the hover towards the surface as the EE closes in on its target across the surface:
    # hover height = min(hover, hover_taper * lateral distance). 0: a constant hover. With a taper the
    # pad meets the surface at its touchdown point instead of docking 3 mm above it.
    hover_taper: float = 0.0
    # engage docks once the EE reached its planned touchdown point (control/docking.py); None: dock
    # on the plan's contact flags alone (capture wherever the EE is within the capture distance)
    dock_gate: DockGateOptions | None = field(default_factory=DockGateOptions)


class TensorInputs:
    """RobotState and Targets as float64 tensors on one device, with per-environment clocks."""

    def __init__(self, state: RobotState, targets: Targets, device: torch.device):
        def T(a):
            return torch.as_tensor(np.asarray(a) if not torch.is_tensor(a) else a, device=device)

        def F(a):
            return T(a).to(DTYPE)

        n = len(state.base_pos)
        self.t = F(np.broadcast_to(np.asarray(targets.t, float), (n,)).copy()
                   if not torch.is_tensor(targets.t) else targets.t)
        self.base_pos, self.base_quat = F(state.base_pos), F(state.base_quat)
        self.base_lin_vel, self.base_ang_vel = F(state.base_lin_vel), F(state.base_ang_vel)
        self.joint_pos, self.joint_vel = F(state.joint_pos), F(state.joint_vel)
        self.ee_pos, self.ee_quat = F(state.ee_pos), F(state.ee_quat)
        self.docked = T(state.docked).to(torch.bool)
        self.tg = targets
        self.plan_pos, self.plan_euler = F(targets.base_pos), F(targets.base_euler)
        self.plan_vel, self.plan_omega = F(targets.base_vel), F(targets.base_omega)
        self.plan_ee = F(targets.ee_pos)
        self.contact = T(targets.contact).to(torch.bool)
        self.thrust_body = F(targets.thrust_body)


class DiffIKController:
    """Whole-body differential IK: plan targets -> joint position targets + feed-forward thrust."""

    name = "diffik"

    def __init__(self, gains: DiffIKGains | None = None, device: str | torch.device = "cpu"):
        self.gains = gains or DiffIKGains()
        self.device = torch.device(device)

    # ------------------------------------------------------------------ protocol
    def reset(self, sim, plan) -> None:
        """sim: the BatchSim; plan: a TrackPlan (every environment tracks it) or a PlanBank."""
        self.sim_desc, self.surface = sim.desc, sim.surface
        self.bank = PlanBank.of(plan)
        self.kin = ArmKinematics(sim.model, sim.desc, self.device)
        self.n, self.zeta, self.nj = sim.n, sim.zeta, sim.nj
        self.dt = sim.dt
        f = dict(dtype=DTYPE, device=self.device)
        _, R_nom = self.kin.forward(self.kin.q_nominal[None])[:2]
        self.face_nominal = R_nom[0]  # (zeta, 3, 3) EE orientation in the body frame at the nominal stance
        self.q_des = torch.zeros((self.n, self.zeta, self.nj), **f)
        self.anchor_pos = torch.full((self.n, self.zeta, 3), torch.nan, **f)
        self.anchor_rot = torch.full((self.n, self.zeta, 3, 3), torch.nan, **f)
        self.dock_time = torch.full((self.n, self.zeta), -torch.inf, **f)
        self.residual = torch.zeros((self.n, self.zeta), **f)
        self.gate = (None if self.gains.dock_gate is None
                     else DockGate(self.n, self.zeta, self.gains.dock_gate, self.device))
        self.reset_envs(np.arange(self.n), sim.joint_pos)

    def switch_plan(self, plan) -> None:
        self.bank = PlanBank.of(plan)

    def reset_envs(self, ids: np.ndarray, joint_pos: np.ndarray) -> None:
        """Environments `ids` start a new run from joints `joint_pos` (len(ids), zeta*n)."""
        ids = torch.as_tensor(np.asarray(ids), device=self.device)
        self.q_des[ids] = torch.as_tensor(np.asarray(joint_pos), dtype=DTYPE,
                                          device=self.device).reshape(-1, self.zeta, self.nj)  # warm start
        self.anchor_pos[ids] = torch.nan
        self.anchor_rot[ids] = torch.nan
        self.dock_time[ids] = -torch.inf
        self.residual[ids] = 0.0
        if self.gate is not None:
            self.gate.reset(ids)

    def act(self, state: RobotState, targets: Targets) -> Command:
        b = TensorInputs(state, self.bank.complete(targets), self.device)
        self._solve(b)
        return Command(joint_targets=self._joints(self.q_des), thrust=self._thrust(b).cpu().numpy(),
                       dock=self._dock(b).cpu().numpy())

    # ------------------------------------------------------------------ parts
    def _joints(self, q: torch.Tensor) -> np.ndarray:
        return q.reshape(self.n, -1).cpu().numpy().copy()

    def _dock(self, b: TensorInputs) -> torch.Tensor:
        if self.gate is None:
            return b.contact.clone()
        return self.gate(b.t, b.contact, b.ee_pos, b.plan_ee, b.docked)

    def _update_anchors(self, b: TensorInputs) -> None:
        """Remember each dock's pose when it engages; forget it when it opens."""
        new = b.docked & torch.isnan(self.anchor_pos[..., 0])
        # also for the arms docked at the start: a randomized start puts the body up to 0.2 m off
        self.anchor_pos = torch.where(new[..., None], b.ee_pos, self.anchor_pos)
        self.anchor_rot = torch.where(new[..., None, None], quat_to_matrix(b.ee_quat), self.anchor_rot)
        self.dock_time = torch.where(new, b.t[:, None], self.dock_time)
        self.anchor_pos = torch.where(b.docked[..., None], self.anchor_pos, torch.nan)
        self.anchor_rot = torch.where(b.docked[..., None, None], self.anchor_rot, torch.nan)

    def ee_goals(self, b: TensorInputs) -> tuple[torch.Tensor, torch.Tensor]:
        """World-frame EE goals (N, zeta, 3), (N, zeta, 3, 3): anchors for docked arms, plan otherwise."""
        self._update_anchors(b)
        g = self.gains
        R_b = euler_to_matrix(b.plan_euler)  # (N, 3, 3)
        pos = b.plan_ee.clone()
        rot = R_b[:, None] @ self.face_nominal  # (N, zeta, 3, 3)
        # hover just above the surface until docked: a pad pressed onto the surface before it reached
        # its touchdown point would be held back there by friction
        xy = pos[..., :2].cpu().numpy()
        h = torch.as_tensor(self.surface.height(xy[..., 0], xy[..., 1]), dtype=DTYPE, device=self.device)
        hover = torch.full_like(h, g.hover)
        if g.hover_taper > 0.0:
            lateral = torch.linalg.norm(b.ee_pos[..., :2] - pos[..., :2], dim=-1)
            hover = torch.minimum(hover, g.hover_taper * lateral)
        free_pos = pos.clone()
        free_pos[..., 2] = torch.maximum(pos[..., 2], h + hover)
        free_rot = rot
        if not self.surface.is_flat():
            # tilt the face onto the surface normal under the target, so it lands flat
            n = torch.as_tensor(self.surface.normals(xy[..., 0], xy[..., 1]), dtype=DTYPE,
                                device=self.device)
            free_rot = align(rot[..., :, 2], -n) @ rot
        d = b.docked
        return (torch.where(d[..., None], self.anchor_pos, free_pos),
                torch.where(d[..., None, None], self.anchor_rot, free_rot))

    def _solve(self, b: TensorInputs) -> None:
        pos_w, rot_w = self.ee_goals(b)
        self.goals = (pos_w, rot_w)
        # Docked arms are posed relative to the planned body (that is what moves the body there);
        # free arms relative to the measured body, so that their EEs reach the world-frame targets
        # whatever the body's own tracking error.
        R_plan, p_plan = euler_to_matrix(b.plan_euler), b.plan_pos
        R_meas, p_meas = quat_to_matrix(b.base_quat), b.base_pos
        blend = torch.where(b.docked, torch.clamp((b.t[:, None] - self.dock_time) / max(self.gains.dock_blend, 1e-9),
                                                  0.0, 1.0), torch.zeros((), dtype=DTYPE, device=self.device))
        rel = rotation_vector(R_meas.transpose(-1, -2) @ R_plan)  # (N, 3)
        R_b = R_meas[:, None] @ rotation_from_vector(blend[..., None] * rel[:, None])  # (N, zeta, 3, 3)
        p_b = p_meas[:, None] + blend[..., None] * (p_plan - p_meas)[:, None]  # (N, zeta, 3)
        RT = R_b.transpose(-1, -2)
        pos_b = (RT @ (pos_w - p_b)[..., None])[..., 0]
        rot_b = RT @ rot_w
        self.q_des, self.residual = self.kin.solve(self.q_des, pos_b, rot_b, self.gains.iterations, self.gains.ik)

    def _thrust(self, b: TensorInputs) -> torch.Tensor:
        thrust = b.thrust_body.clone()
        g = self.gains
        if g.thrust_kp or g.thrust_kd:
            f_world = g.thrust_kp * (b.plan_pos - b.base_pos) + g.thrust_kd * (b.plan_vel - b.base_lin_vel)
            R = quat_to_matrix(b.base_quat)
            thrust = thrust + (R.transpose(-1, -2) @ f_world[..., None])[..., 0]  # world -> body frame
        return thrust
