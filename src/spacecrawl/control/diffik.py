"""Differential inverse kinematics whole-body controller (paper §5.4, first baseline).

The body has no actuator of its own besides the thrusters: it is moved by the docked arms. So the
whole-body problem is posed per arm in the *planned* body frame:

- a docked arm must hold its EE where the dock holds it (its anchor, the pose captured when it
  docked) while the body sits at the planned pose: its 6 joints are the DLS solution of that 6-D
  relative pose. Position-servoing the joints there makes the closed chains push the body onto
  its planned pose (the joint servos' stiffness kp=100, damping kd=10 are what moves the body);
- a free (swing) arm must put its EE at the planned position with the docking face pointing into
  the surface (the nominal-stance face orientation, tilted onto the surface normal under the target).

Each 50 Hz step takes `iterations` DLS steps (weights: `arm_ik.IKWeights`) warm-started from the
previous solution, which tracks the converged IK solution of slowly moving targets. Targets are
joint positions for the PD servos. Thrust: the plan's feed-forward body-frame thrust, plus optional
base-position feedback (`thrust_kp`, `thrust_kd`, off by default so that the arms do the tracking,
as in the paper's baselines). Dock commands follow the plan's contact flags.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from spacecrawl.control.arm_ik import ArmKinematics, IKWeights
from spacecrawl.control.frames import align, euler_to_matrix, quat_to_matrix
from spacecrawl.control.interface import Command, RobotState, Targets


@dataclass(frozen=True)
class DiffIKGains:
    ik: IKWeights = field(default_factory=IKWeights)
    iterations: int = 3  # DLS iterations per control step (warm started; 3 converge to ~1e-6 m)
    thrust_kp: float = 0.0  # N/m, base position error -> thrust (0: feed-forward only)
    thrust_kd: float = 0.0  # N s/m, base velocity error -> thrust


class DiffIKController:
    """Whole-body differential IK: plan targets -> joint position targets + feed-forward thrust."""

    name = "diffik"

    def __init__(self, gains: DiffIKGains | None = None):
        self.gains = gains or DiffIKGains()

    # ------------------------------------------------------------------ protocol
    def reset(self, sim, plan) -> None:
        self.sim_desc = sim.desc
        self.surface = sim.surface
        self.kin = ArmKinematics(sim.model, sim.desc)
        self.n, self.zeta, self.nj = sim.n, sim.zeta, sim.nj
        self.dt = sim.dt
        _, R_nom = self.kin.fk(np.tile(np.asarray(sim.desc.nominal_joints, float), self.zeta))
        self.face_nominal = R_nom  # (zeta, 3, 3) EE orientation in the body frame at the nominal stance
        self.q_des = sim.joint_pos.copy()  # warm start: where the joints are
        self.anchor_pos = np.full((self.n, self.zeta, 3), np.nan)
        self.anchor_rot = np.full((self.n, self.zeta, 3, 3), np.nan)
        self.residual = np.zeros((self.n, self.zeta))

    def act(self, state: RobotState, targets: Targets) -> Command:
        self._solve(state, targets)
        return Command(joint_targets=self.q_des.copy(), thrust=self._thrust(state, targets),
                       dock=np.asarray(targets.contact, bool).copy())

    # ------------------------------------------------------------------ parts
    def _update_anchors(self, state: RobotState) -> None:
        """Remember each dock's pose when it engages; forget it when it opens."""
        new = state.docked & np.isnan(self.anchor_pos[..., 0])
        if new.any():
            self.anchor_pos[new] = state.ee_pos[new]
            self.anchor_rot[new] = quat_to_matrix(state.ee_quat[new])
        self.anchor_pos[~state.docked] = np.nan
        self.anchor_rot[~state.docked] = np.nan

    def ee_goals(self, state: RobotState, targets: Targets) -> tuple[np.ndarray, np.ndarray]:
        """World-frame EE goals (N, zeta, 3), (N, zeta, 3, 3): anchors for docked arms, plan otherwise."""
        self._update_anchors(state)
        R_b = euler_to_matrix(targets.base_euler)  # (N, 3, 3)
        pos = np.array(targets.ee_pos, float)
        rot = np.einsum("nij,ajk->naik", R_b, self.face_nominal)
        flat = self.surface.is_flat()
        for e in range(self.n):
            for i in range(self.zeta):
                if state.docked[e, i]:
                    pos[e, i], rot[e, i] = self.anchor_pos[e, i], self.anchor_rot[e, i]
                elif not flat:
                    # tilt the face onto the surface normal under the target, so it lands flat
                    n = self.surface.normal(pos[e, i, 0], pos[e, i, 1])
                    rot[e, i] = align(rot[e, i][:, 2], -n) @ rot[e, i]
        return pos, rot

    def _solve(self, state: RobotState, targets: Targets) -> None:
        pos_w, rot_w = self.ee_goals(state, targets)
        R_b = euler_to_matrix(targets.base_euler)
        p_b = np.asarray(targets.base_pos, float)
        for e in range(self.n):
            RT = R_b[e].T
            pos_b = (pos_w[e] - p_b[e]) @ RT.T  # R^T (p - p_b), row-wise
            rot_b = RT @ rot_w[e]
            self.q_des[e], self.residual[e] = self.kin.solve(self.q_des[e], pos_b, rot_b, self.gains.iterations,
                                                             self.gains.ik)

    def _thrust(self, state: RobotState, targets: Targets) -> np.ndarray:
        thrust = np.array(targets.thrust_body, float)
        g = self.gains
        if g.thrust_kp or g.thrust_kd:
            f_world = g.thrust_kp * (targets.base_pos - state.base_pos) + g.thrust_kd * (targets.base_vel
                                                                                          - state.base_lin_vel)
            R = quat_to_matrix(state.base_quat)
            thrust += np.einsum("nji,nj->ni", R, f_world)  # world -> body frame
        return thrust
