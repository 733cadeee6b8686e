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
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from spacecrawl.control.arm_ik import ArmKinematics, IKWeights
from spacecrawl.control.docking import DockGate, DockGateOptions
from spacecrawl.frames import align, euler_to_matrix, quat_to_matrix, rotation_from_vector, rotation_vector
from spacecrawl.control.interface import Command, RobotState, Targets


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
        self.dock_time = np.full((self.n, self.zeta), -np.inf)
        self.residual = np.zeros((self.n, self.zeta))
        self.gate = None if self.gains.dock_gate is None else DockGate(self.n, self.zeta, self.gains.dock_gate)

    def act(self, state: RobotState, targets: Targets) -> Command:
        self._solve(state, targets)
        return Command(joint_targets=self.q_des.copy(), thrust=self._thrust(state, targets),
                       dock=self._dock(state, targets))

    # ------------------------------------------------------------------ parts
    def _dock(self, state: RobotState, targets: Targets) -> np.ndarray:
        if self.gate is None:
            return np.asarray(targets.contact, bool).copy()
        return self.gate(state, targets)

    def _update_anchors(self, state: RobotState) -> None:
        """Remember each dock's pose when it engages; forget it when it opens."""
        new = state.docked & np.isnan(self.anchor_pos[..., 0])
        if new.any():
            self.anchor_pos[new] = state.ee_pos[new]
            self.anchor_rot[new] = quat_to_matrix(state.ee_quat[new])
            # also for the arms docked at the start: a randomized start puts the body up to 0.2 m off
            self.dock_time[new] = state.t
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
                else:
                    # hover just above the surface until docked: a pad pressed onto the surface before
                    # it reached its touchdown point would be held back there by friction
                    h = float(self.surface.height(pos[e, i, 0], pos[e, i, 1]))
                    hover = self.gains.hover
                    if self.gains.hover_taper > 0.0:
                        lateral = float(np.linalg.norm(state.ee_pos[e, i, :2] - pos[e, i, :2]))
                        hover = min(hover, self.gains.hover_taper * lateral)
                    pos[e, i, 2] = max(pos[e, i, 2], h + hover)
                    if not flat:
                        # tilt the face onto the surface normal under the target, so it lands flat
                        n = self.surface.normal(pos[e, i, 0], pos[e, i, 1])
                        rot[e, i] = align(rot[e, i][:, 2], -n) @ rot[e, i]
        return pos, rot

    def _solve(self, state: RobotState, targets: Targets) -> None:
        pos_w, rot_w = self.ee_goals(state, targets)
        self.goals = (pos_w, rot_w)
        # Docked arms are posed relative to the planned body (that is what moves the body there);
        # free arms relative to the measured body, so that their EEs reach the world-frame targets
        # whatever the body's own tracking error.
        R_plan, p_plan = euler_to_matrix(targets.base_euler), np.asarray(targets.base_pos, float)
        R_meas, p_meas = quat_to_matrix(state.base_quat), np.asarray(state.base_pos, float)
        blend = np.where(state.docked, np.clip((state.t - self.dock_time) / max(self.gains.dock_blend, 1e-9),
                                               0.0, 1.0), 0.0)
        for e in range(self.n):
            rel = rotation_vector(R_meas[e].T @ R_plan[e])
            R_b = np.stack([R_meas[e] @ rotation_from_vector(b * rel) for b in blend[e]])  # (zeta, 3, 3)
            p_b = p_meas[e] + blend[e][:, None] * (p_plan[e] - p_meas[e])  # (zeta, 3)
            RT = np.swapaxes(R_b, -1, -2)
            pos_b = np.einsum("aij,aj->ai", RT, pos_w[e] - p_b)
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
