"""The learned controller as a residual on a base controller: one definition for training
(learn/plan_env.py) and deployment (learn/controller.py). The base is the impedance baseline fed
previewed targets (control/lead.py, `[env.base]` of the training config, "base" in policy.json);
`track --controller rl-base` runs it alone, to show what the network adds.

    joint targets = baseline joint targets + joint_action_scale * a[:n_dof]   (clipped to the limits)
    thrust        = baseline thrust        + thrust_action_scale * a[n_dof:]   (N, body axes)
    joint torque  = the baseline's feed-forward (model terms and planned contact forces)
    docks         = the baseline's arrival-gated dock commands (the plan's gait)

Why: on 2 CPU cores the policy gets ~10^6-10^7 samples, three orders of magnitude fewer than the
paper's. A zero action reproduces the impedance baseline exactly, so PPO starts from a controller
that already tracks and only has to learn corrections (the momentum coupling the baseline's
per-arm IK ignores, the lag of the PD servos, mass mismatch, noise). The policy sees the plan one
step ahead and at preview offsets (`PlanBank.sample`), removing the lag the paper reports.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spacecrawl.control.interface import Command, RobotState
from spacecrawl.control import track_plan
from spacecrawl.frames import euler_to_matrix, quat_to_matrix
from spacecrawl.learn.observations import ObsState, build_obs
from spacecrawl.learn.targets import TargetSample
from spacecrawl.surface import Surface

ACTION_CLIP = 5.0  # raw action units; keeps a wild Gaussian sample from saturating everything


class PlanBank(track_plan.PlanBank):
    """The controllers' plan bank (control/track_plan.py), also sampled as observation targets."""

    def sample(self, plan_id: np.ndarray, k: np.ndarray) -> TargetSample:
        """Targets of plan `plan_id[e]` at sample `k[e]` (held at the plan's last sample after its end)."""
        g = {key: self.gather(key, plan_id, k) for key in ("base_pos", "base_euler", "base_vel", "ee_pos",
                                                          "contact", "thrust_body")}
        return TargetSample(g["base_pos"], euler_to_matrix(g["base_euler"]), g["base_vel"], g["ee_pos"],
                            g["contact"].astype(bool), thrust_body=g["thrust_body"])


class NominalBase:
    """The base of the paper's own formulation ("direct" actions): the nominal stance, no thrust and
    no feed-forward torque, docks from the plan's gait through the one dock gate. A policy on it
    commands joint targets = nominal + joint_action_scale * a and thrust = thrust_action_scale * a,
    the paper's 27-D action; `compose` and the observation are the residual's own."""

    name = "nominal"

    def reset(self, sim, plan) -> None:
        from spacecrawl.control.docking import DockGate

        self.n = sim.n
        self.q_nominal = joint_vectors(sim.desc)[0]
        self.gate = DockGate(sim.n, sim.zeta)
        self.gate.reset(np.arange(sim.n))

    def reset_envs(self, ids: np.ndarray, joint_pos: np.ndarray) -> None:
        self.gate.reset(np.asarray(ids))

    def act(self, state: RobotState, targets) -> Command:
        n = len(state.base_pos)
        dock = self.gate.numpy(np.broadcast_to(np.asarray(targets.t, float), (n,)), targets.contact, state.ee_pos,
                               targets.ee_pos, state.docked)
        return Command(joint_targets=np.tile(self.q_nominal, (n, 1)), thrust=np.zeros((n, 3)), dock=dock,
                       joint_torque=np.zeros((n, len(self.q_nominal))))


def make_base(kind: str, lead=None):
    """The base a plan-window policy acts on: "impedance" (control/lead.py with `lead` options: the
    residual controller) or "nominal" (NominalBase: the paper's direct actions)."""
    if kind == "nominal":
        return NominalBase()
    from spacecrawl.control.lead import LeadImpedanceController

    return LeadImpedanceController(lead)


@dataclass(frozen=True)
class ResidualSpec:
    joint_action_scale: float
    thrust_action_scale: float
    preview_steps: tuple[int, ...]  # preview offsets in control steps after the next sample


def joint_vectors(desc) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nominal joints and joint limits of every arm, arm-major (zeta*n,) each."""
    q_nominal = np.tile(np.asarray(desc.nominal_joints, float), desc.n_arms)
    lower = np.tile([j.range[0] for j in desc.joints], desc.n_arms)
    upper = np.tile([j.range[1] for j in desc.joints], desc.n_arms)
    return q_nominal, lower, upper


def obs_state(s: RobotState) -> ObsState:
    return ObsState(s.base_pos, quat_to_matrix(s.base_quat), s.base_lin_vel, s.base_ang_vel, s.joint_pos,
                    s.joint_vel, s.ee_pos, quat_to_matrix(s.ee_quat)[..., :, 2], s.docked)


def observation_targets(bank: PlanBank, plan_id: np.ndarray, k: np.ndarray,
                        spec: ResidualSpec) -> tuple[TargetSample, list[TargetSample]]:
    """What the observation at plan sample k shows of the plan: the targets for k+1 and the previews."""
    return bank.sample(plan_id, k + 1), [bank.sample(plan_id, k + 1 + d) for d in spec.preview_steps]


def observation(s: ObsState, bank: PlanBank, plan_id: np.ndarray, k: np.ndarray, spec: ResidualSpec,
                base: Command, q_nominal: np.ndarray, prev_action: np.ndarray, surface: Surface,
                targets: tuple[TargetSample, list[TargetSample]] | None = None) -> np.ndarray:
    """The policy observation at plan sample k (the current time): targets for k+1 and previews
    (`targets`: observation_targets of the same arguments, when several observations share them)."""
    target, previews = targets or observation_targets(bank, plan_id, k, spec)
    return build_obs(s, target, previews, base.joint_targets, q_nominal, prev_action, surface, base.thrust)


def compose(base: Command, action: np.ndarray, spec: ResidualSpec, lower: np.ndarray,
            upper: np.ndarray) -> Command:
    """The command sent to the robot: baseline plus the scaled (clipped) action."""
    a = np.clip(action, -ACTION_CLIP, ACTION_CLIP)
    n_dof = base.joint_targets.shape[1]
    q = np.clip(base.joint_targets + spec.joint_action_scale * a[:, :n_dof], lower, upper)
    thrust = base.thrust + spec.thrust_action_scale * a[:, n_dof:]
    return Command(joint_targets=q, thrust=thrust, dock=base.dock, joint_torque=base.joint_torque)
