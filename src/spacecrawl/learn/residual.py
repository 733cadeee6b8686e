"""The learned controller as a residual on a base controller: one definition for training
(learn/env.py) and deployment (learn/controller.py). The base is the impedance baseline fed
previewed targets (control/lead.py, `[env.base]` of the training config, "base" in policy.json);
`track --controller rl-base` runs it alone, to show what the network adds.

    joint targets = baseline joint targets + joint_action_scale * a[:n_dof]   (clipped to the limits)
    thrust        = baseline thrust        + thrust_action_scale * a[n_dof:n_dof+3]   (N, body axes)
    body offset   = body_action_scale * a[n_dof+3:]   (optional, 6-D: m and rad, body axes)
    joint torque  = the baseline's feed-forward (model terms and planned contact forces)
    docks         = the baseline's arrival-gated dock commands (the plan's gait)

Why: on 2 CPU cores the policy gets ~10^6-10^7 samples, three orders of magnitude fewer than the
paper's. A zero action reproduces the impedance baseline exactly, so PPO starts from a controller
that already tracks and only has to learn corrections (the momentum coupling the baseline's
per-arm IK ignores, the lag of the PD servos, mass mismatch, noise). The policy sees the plan one
step ahead and at preview offsets (`PlanBank.sample`), removing the lag the paper reports.

The optional body action (`body_action_scale` > 0) moves the body by a small pose offset the way
the base moves it: every docked arm's joints shift by J_i(q)^-1 times the change of its anchor's
pose in the body frame (`body_map`). Moving the body with joint residuals alone needs every docked
joint to move in concert; independent Gaussian exploration of 24 joints mostly squeezes the docks
against each other instead, which is why no run has learned to reduce the body's error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from spacecrawl.control.interface import Command, RobotState
from spacecrawl.geometry import quat_to_matrix
from spacecrawl.learn.observations import ObsState, build_obs
from spacecrawl.plan.bank import PlanBank
from spacecrawl.plan.targets import Targets
from spacecrawl.surface import Surface
from spacecrawl.geometry import tensors as torch_geometry

ACTION_CLIP = 5.0  # raw action units; keeps a wild Gaussian sample from saturating everything


class NominalBase:
    """The base of the paper's own formulation ("direct" actions): the nominal stance, no thrust and
    no feed-forward torque, docks from the plan's gait through the one dock gate. A policy on it
    commands joint targets = nominal + joint_action_scale * a and thrust = thrust_action_scale * a,
    the paper's 27-D action; `compose` and the observation are the residual's own."""

    name = "nominal"

    def __init__(self, gate=None):
        """gate: control/docking.py DockGateOptions (None: the baselines' default gate)."""
        self.gate_options = gate

    def reset(self, sim, plan) -> None:
        from spacecrawl.control.docking import DockGate

        self.n = sim.n
        self.q_nominal = joint_vectors(sim.desc)[0]
        self.gate = DockGate(sim.n, sim.zeta, self.gate_options, device=sim.device)  # where the simulation runs
        self.gate.reset(np.arange(sim.n))

    def reset_envs(self, ids, joint_pos=None) -> None:
        self.gate.reset(ids)

    def act(self, state: RobotState, targets) -> Command:
        """NumPy state and targets give a NumPy command (deployment); tensors give tensors (training)."""
        host = not torch.is_tensor(state.ee_pos)
        dev, f64 = self.gate.contact_start.device, self.gate.contact_start.dtype
        n = len(state.base_pos)
        T = lambda x, dtype=f64: torch.as_tensor(x, device=dev).to(dtype)  # noqa: E731
        t = T(targets.t).expand(n)
        dock = self.gate(t, T(targets.contact, torch.bool), T(state.ee_pos), T(targets.ee_pos),
                         T(state.docked, torch.bool))
        dtype = f64 if host else state.ee_pos.dtype
        z = lambda *shape: torch.zeros(shape, dtype=dtype, device=dev)  # noqa: E731
        cmd = Command(joint_targets=T(self.q_nominal, dtype).expand(n, -1).clone(), thrust=z(n, 3), dock=dock,
                      joint_torque=z(n, len(self.q_nominal)))
        return _numpy_command(cmd) if host else cmd


def _numpy_command(cmd: Command) -> Command:
    f = lambda x: None if x is None else (x.detach().cpu().numpy().copy() if torch.is_tensor(x) else x)  # noqa: E731
    return Command(joint_targets=f(cmd.joint_targets), thrust=f(cmd.thrust), dock=f(cmd.dock),
                   joint_torque=f(cmd.joint_torque))


def make_base(kind: str, lead=None):
    """The base a plan-window policy acts on: "impedance" (control/lead.py with `lead` options: the
    residual controller) or "nominal" (NominalBase: the paper's direct actions, docking through the
    gate of `lead`'s dock options, as the impedance base does; None: the baselines' gate)."""
    if kind == "nominal":
        return NominalBase(None if lead is None else lead.gate)
    from spacecrawl.control.lead import LeadImpedanceController

    return LeadImpedanceController(lead)


@dataclass(frozen=True)
class ResidualSpec:
    joint_action_scale: float
    thrust_action_scale: float
    preview_steps: tuple[int, ...]  # preview offsets in control steps after the next sample
    body_action_scale: tuple[float, float] = (0.0, 0.0)  # m, rad per unit of the body action; 0: none

    @property
    def body_actions(self) -> int:
        return body_action_size(self.body_action_scale)


def body_action_size(body_action_scale) -> int:
    """Size of the body action: 6 (offset, rotation vector) when either scale is set, else 0."""
    return 6 if any(body_action_scale) else 0


BODY_MAP_DAMPING = 0.01  # m: the damped inverse of the arm Jacobian, so that a stretched arm's map stays bounded


def body_map(kin, joint_targets, docked) -> torch.Tensor:
    """(N, zeta*nj, 6): the joint offsets per unit body offset (translation, rotation vector, body
    frame) that keep every docked arm's EE where it is in the world; zero for free arms.

    An anchor at x (body frame) seen from a body moved by (dp, dtheta) lies at x - dp - dtheta x x
    and turns by -dtheta; the arm follows with dq = J(q)^-1 of that twist (damped least squares at
    the joint targets, the pose the base commands). torch tensors or NumPy arrays in, a tensor out."""
    q = torch.as_tensor(joint_targets).to(torch.float64)
    N, zeta = q.shape[0], kin.zeta
    q = q.reshape(N, zeta, -1).to(kin.device)
    x, _, J = kin.jacobian(q)  # (N, zeta, 3), (N, zeta, 6, nj)
    eye = torch.eye(3, dtype=q.dtype, device=q.device).expand(N, zeta, 3, 3)
    skew = torch.zeros((N, zeta, 3, 3), dtype=q.dtype, device=q.device)
    skew[..., 0, 1], skew[..., 0, 2], skew[..., 1, 2] = -x[..., 2], x[..., 1], -x[..., 0]
    skew = skew - skew.transpose(-1, -2)
    twist = torch.cat([torch.cat([-eye, skew], -1), torch.cat([torch.zeros_like(eye), -eye], -1)], -2)  # (N, zeta, 6, 6)
    JT = J.transpose(-1, -2)
    reg = BODY_MAP_DAMPING ** 2 * torch.eye(J.shape[-1], dtype=q.dtype, device=q.device)
    dq = torch.linalg.solve(JT @ J + reg, JT @ twist)  # (N, zeta, nj, 6)
    d = torch.as_tensor(docked, device=q.device).to(torch.bool)
    dq = torch.where(d[..., None, None], dq, 0.0)
    return dq.reshape(N, -1, 6)


def joint_vectors(desc) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Nominal joints and joint limits of every arm, arm-major (zeta*n,) each."""
    q_nominal = np.tile(np.asarray(desc.nominal_joints, float), desc.n_arms)
    lower = np.tile([j.range[0] for j in desc.joints], desc.n_arms)
    upper = np.tile([j.range[1] for j in desc.joints], desc.n_arms)
    return q_nominal, lower, upper


def obs_state(s: RobotState) -> ObsState:
    """What the observation reads of a state (NumPy arrays or tensors)."""
    q2m = torch_geometry.quat_to_matrix if torch.is_tensor(s.base_quat) else quat_to_matrix
    return ObsState(s.base_pos, q2m(s.base_quat), s.base_lin_vel, s.base_ang_vel, s.joint_pos,
                    s.joint_vel, s.ee_pos, q2m(s.ee_quat)[..., :, 2], s.docked)


def observation_targets(bank: PlanBank, plan_id, k, spec: ResidualSpec) -> tuple[Targets, list[Targets]]:
    """What the observation at plan sample k shows of the plan: the targets for k+1 and the previews."""
    return bank.sample(plan_id, k + 1), [bank.sample(plan_id, k + 1 + d) for d in spec.preview_steps]


def observation(s: ObsState, bank: PlanBank, plan_id, k, spec: ResidualSpec, base: Command, q_nominal, prev_action,
                surface: Surface, targets: tuple[Targets, list[Targets]] | None = None) -> torch.Tensor:
    """The policy observation at plan sample k (the current time): targets for k+1 and previews
    (`targets`: observation_targets of the same arguments, when several observations share them)."""
    target, previews = targets or observation_targets(bank, plan_id, k, spec)
    return build_obs(s, target, previews, base.joint_targets, q_nominal, prev_action, surface, base.thrust)


def compose(base: Command, action, spec: ResidualSpec, lower, upper, body: torch.Tensor | None = None) -> Command:
    """The command sent to the robot: baseline plus the scaled (clipped) action. A NumPy base gives
    a NumPy command (deployment); a tensor base gives tensors on its device (training).
    body: `body_map` at the base's joint targets, required when the spec has a body action."""
    host = not torch.is_tensor(base.joint_targets)
    q0 = torch.as_tensor(base.joint_targets)
    T = lambda x: torch.as_tensor(x, device=q0.device).to(q0.dtype)  # noqa: E731
    a = torch.clamp(T(action), -ACTION_CLIP, ACTION_CLIP)
    n_dof = q0.shape[1]
    dq = spec.joint_action_scale * a[:, :n_dof]
    if spec.body_actions:
        lin, ang = spec.body_action_scale
        offset = a[:, n_dof + 3:n_dof + 9] * T([lin] * 3 + [ang] * 3)
        dq = dq + (T(body) @ offset[..., None])[..., 0]
    q = torch.clamp(q0 + dq, T(lower), T(upper))
    thrust = T(base.thrust) + spec.thrust_action_scale * a[:, n_dof:n_dof + 3]
    cmd = Command(joint_targets=q, thrust=thrust, dock=base.dock, joint_torque=base.joint_torque)
    return _numpy_command(cmd) if host else cmd
