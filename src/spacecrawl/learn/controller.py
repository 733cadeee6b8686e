"""The learned tracking controller: an exported PPO policy (learn/train.py) behind the
Controller protocol.

It rebuilds exactly the training observation (learn/observations.py): the plan is sampled one
policy step ahead (the state the action produces) and at the preview offsets the policy was
trained with; the joint reference comes from the same IK; docks follow the plan's gait through
the one dock gate (control/docking.py), as in training.

Files: `policy.pt` (TorchScript: observation -> action, normalizer included) and `policy.json`
beside it (action scales, preview offsets, sizes).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from spacecrawl.control.interface import Command, RobotState, Targets
from spacecrawl.errors import SpacecrawlError
from spacecrawl.control.docking import DockGate
from spacecrawl.robot.kinematics import NumpyArmKinematics as ArmKinematics
from spacecrawl.learn.observations import ObsState, build_obs, ik_targets, obs_size, thrust_reference
from spacecrawl.frames import euler_to_matrix, quat_to_matrix
from spacecrawl.learn.targets import PlanTargets, TargetSample, thrust_feedforward


PLAN_BASES = ("impedance", "nominal")  # policies trained on plan windows, and what their action adds to

# Where the shipped policy lives (a training run's export/ copied into the package).
SHIPPED_POLICY = Path(__file__).resolve().parent / "policy"


def default_policy_path() -> Path:
    if not (SHIPPED_POLICY / "policy.pt").is_file():
        raise SpacecrawlError(f"no shipped policy in {SHIPPED_POLICY}; train one (spacecrawl train --config cpu) "
                              "and pass --policy OUT/export")
    return SHIPPED_POLICY


# Where the shipped policy of the paper's formulation lives (`--controller rl-paper`).
SHIPPED_PAPER_POLICY = Path(__file__).resolve().parent / "policy_paper"


def paper_policy_path() -> Path:
    if not (SHIPPED_PAPER_POLICY / "policy.pt").is_file():
        raise SpacecrawlError(f"no rl-paper policy shipped in {SHIPPED_PAPER_POLICY}; train one (spacecrawl train "
                              "--config direct --out RUN), then spacecrawl ship RUN --dest "
                              f"{SHIPPED_PAPER_POLICY}, or pass --policy RUN/export")
    return SHIPPED_PAPER_POLICY


def make_policy_controller(policy: str | Path | None = None, **_ignored):
    """Factory for the tracking harness: `register_controller("rl", make_policy_controller)`.
    A policy trained on plan windows (policy.json `base_controller = "impedance"`) runs as a
    residual on the impedance baseline; one trained on synthetic targets on its IK reference."""
    path = policy if policy is not None else default_policy_path()
    _, meta = resolve_policy(path)
    if json.loads(meta.read_text()).get("base_controller") in PLAN_BASES:
        return ResidualPolicyController(path)
    return PolicyController(path)


def make_base_controller(policy: str | Path | None = None, **_ignored):
    """The residual policy's base alone (a zero residual): the ablation that shows what the network
    adds to its base. `track --controller rl-base [--policy FILE]`."""
    _, meta = resolve_policy(policy if policy is not None else default_policy_path())
    m = json.loads(meta.read_text())
    if m.get("base_controller") not in PLAN_BASES:
        raise SpacecrawlError(f"{meta.parent} is not a residual policy; it has no base controller")
    return base_controller(m)


def base_controller(meta: dict):
    """A plan-window policy's base from its policy.json: impedance on previewed targets (the
    residual), or the nominal stance (direct actions); policies shipped before the preview base
    have no "base" and get plain impedance."""
    from spacecrawl.control.lead import LeadOptions
    from spacecrawl.learn.residual import make_base

    return make_base(meta.get("base_controller", "impedance"), LeadOptions(**meta.get("base", {})))


def resolve_policy(path: str | Path) -> tuple[Path, Path]:
    """policy.pt and policy.json from a file or a directory (a training run's OUT or OUT/export)."""
    p = Path(path)
    for d in (p, p / "export"):
        if d.is_dir() and (d / "policy.pt").is_file():
            p = d / "policy.pt"
            break
    meta = p.with_name("policy.json")
    if not p.is_file() or not meta.is_file():
        raise SpacecrawlError(f"no exported policy at {path} (expected policy.pt with policy.json beside it)")
    return p, meta


def load_policy(policy_path: str | Path, n_threads: int = 1) -> tuple[dict, torch.jit.ScriptModule]:
    """policy.json's metadata and the TorchScript network, for inference on n_threads."""
    pt, meta = resolve_policy(policy_path)
    torch.set_num_threads(n_threads)
    return json.loads(meta.read_text()), torch.jit.load(str(pt), map_location="cpu").eval()


def check_robot(meta: dict, desc) -> None:
    """One-line error when the policy was trained for a robot of other observation/action sizes."""
    want = obs_size(desc.n_arms, desc.n_arms * desc.n_joints, len(meta["preview_s"]))
    if want != meta["obs_size"] or desc.action_size != meta["action_size"]:
        raise SpacecrawlError(f"policy was trained for robot '{meta['robot']}' (obs {meta['obs_size']}, "
                              f"action {meta['action_size']}); this robot needs obs {want}, action {desc.action_size}")


class PolicyController:
    """Controller protocol implementation for `--controller rl`."""

    name = "rl"

    def __init__(self, policy_path: str | Path, n_threads: int = 1):
        self.meta, self.net = load_policy(policy_path, n_threads)
        self.preview_s = tuple(self.meta["preview_s"])

    def reset(self, sim, plan) -> None:
        desc = sim.desc
        self.sim_desc, self.surface, self.n = desc, sim.surface, sim.n
        self.zeta, self.n_dof = desc.n_arms, desc.n_arms * desc.n_joints
        check_robot(self.meta, desc)
        self.dt = 1.0 / desc.policy_hz
        self.kin = ArmKinematics(desc)
        self.q_nominal = np.tile(self.kin.q_nominal, self.zeta)
        self.plan = PlanTargets.from_plan(plan) if plan is not None else None
        self.prev_action = np.zeros((self.n, desc.action_size))
        self.q_ref = sim.joint_pos.copy()
        self._ref_iters = 10  # converge from the start pose once, then warm-start
        self.dock_gate = DockGate(self.n, self.zeta)
        self.dock_gate.reset(np.arange(self.n), sim.docked)

    def switch_plan(self, plan) -> None:
        self.plan = PlanTargets.from_plan(plan)

    def _sample(self, t: float, targets: Targets) -> TargetSample:
        if self.plan is not None:
            return self.plan.sample(np.full(self.n, t))
        # No plan given: hold the current targets over the preview (the paper's one-target feed).
        return TargetSample(targets.base_pos, euler_to_matrix(targets.base_euler), targets.base_vel, targets.ee_pos,
                            np.asarray(targets.contact, bool), thrust_body=targets.thrust_body)

    def act(self, state: RobotState, targets: Targets) -> Command:
        m = self.meta
        target = self._sample(state.t + self.dt, targets)
        previews = [self._sample(state.t + self.dt + d, targets) for d in self.preview_s]
        s = ObsState(state.base_pos, quat_to_matrix(state.base_quat), state.base_lin_vel, state.base_ang_vel,
                     state.joint_pos, state.joint_vel, state.ee_pos, quat_to_matrix(state.ee_quat)[..., :, 2],
                     state.docked)
        feedback = m.get("reference_feedback", False)
        if m["residual"]:
            ee_b, nrm_b = ik_targets(target, self.surface, s if feedback else None)
            q0 = self.q_ref.reshape(self.n, self.zeta, -1)
            self.q_ref = self.kin.ik(q0, ee_b, nrm_b, iters=self._ref_iters).reshape(self.n, -1)
            self._ref_iters = m["ik_iters"]
        else:
            self.q_ref = np.tile(self.q_nominal, (self.n, 1))
        ff = (thrust_feedforward(target, self.sim_desc.total_mass) if m.get("thrust_feedforward", False)
              else np.zeros((self.n, 3)))
        if feedback:
            ff = thrust_reference(target, ff, s, m["thrust_kp"], m["thrust_kd"])
        obs = build_obs(s, target, previews, self.q_ref, self.q_nominal, self.prev_action, self.surface, ff)
        with torch.inference_mode():
            a = self.net(obs).numpy().astype(float)
        a = np.clip(a, -m["action_clip"], m["action_clip"])
        self.prev_action = a
        lo = np.tile(self.kin.lower, self.zeta)
        hi = np.tile(self.kin.upper, self.zeta)
        q_cmd = np.clip(self.q_ref + m["joint_action_scale"] * a[:, : self.n_dof], lo, hi)
        dock = self.dock_gate.numpy(np.full(self.n, state.t + self.dt), target.contact, state.ee_pos, target.ee_pos,
                              state.docked)
        return Command(joint_targets=q_cmd, thrust=ff + m["thrust_action_scale"] * a[:, self.n_dof:], dock=dock)


class ResidualPolicyController:
    """The learned controller of learn/residual.py: impedance baseline + policy residual.

    Training (learn/plan_env.py) and this controller call the same `observation` and `compose`;
    the plan is indexed by the control step (the harness feeds it at 50 Hz, sample k at t_k)."""

    name = "rl"

    def __init__(self, policy_path: str | Path, n_threads: int = 1):
        self.meta, self.net = load_policy(policy_path, n_threads)
        self.base = base_controller(self.meta)

    def reset(self, sim, plan) -> None:
        from spacecrawl.learn.residual import PlanBank, ResidualSpec, joint_vectors

        desc, m = sim.desc, self.meta
        self.zeta, self.n_dof, self.n = desc.n_arms, desc.n_arms * desc.n_joints, sim.n
        check_robot(m, desc)
        if plan is None:
            raise SpacecrawlError("the residual policy tracks a plan; none was given")
        self.surface, self.dt = sim.surface, float(plan.t[1] - plan.t[0])
        self.t0 = float(plan.t[0])
        self.bank = PlanBank([plan])
        self.spec = ResidualSpec(m["joint_action_scale"], m["thrust_action_scale"],
                                 tuple(int(round(p * m["policy_hz"])) for p in m["preview_s"]))
        self.q_nominal, self.lower, self.upper = joint_vectors(desc)
        self.prev_action = np.zeros((self.n, desc.action_size))
        self.base.reset(sim, plan)

    def switch_plan(self, plan) -> None:
        from spacecrawl.learn.residual import PlanBank

        self.bank = PlanBank([plan])
        self.base.switch_plan(plan)

    def act(self, state: RobotState, targets: Targets) -> Command:
        from spacecrawl.learn.residual import compose, obs_state, observation

        base = self.base.act(state, targets)
        k = np.full(self.n, int(round((state.t - self.t0) / self.dt)))
        obs = observation(obs_state(state), self.bank, np.zeros(self.n, int), k, self.spec, base, self.q_nominal,
                          self.prev_action, self.surface)
        with torch.inference_mode():
            a = self.net(obs).numpy().astype(float)
        a = np.clip(a, -self.meta["action_clip"], self.meta["action_clip"])
        self.prev_action = a
        return compose(base, a, self.spec, self.lower, self.upper)
