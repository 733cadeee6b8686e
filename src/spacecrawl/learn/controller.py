"""The learned tracking controller: an exported PPO policy (learn/train.py) behind the
Controller protocol.

It rebuilds exactly the training observation (learn/residual.py `observation`): the plan is
sampled one policy step ahead (the state the action produces) and at the preview offsets the
policy was trained with; the action is added to the same base controller as in training
(impedance on previewed targets, or the nominal stance for direct actions), whose docks follow
the plan's gait through the one dock gate (control/docking.py).

Files: `policy.pt` (the actor's tensors, learn/policy_file.py: observation -> action, normalizer
included) and `policy.json` beside it (action scales, preview offsets, sizes, the network's shape).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from spacecrawl.control.interface import Command, RobotState
from spacecrawl.plan.targets import Targets
from spacecrawl.errors import SpacecrawlError
from spacecrawl.learn.observations import obs_size
from spacecrawl.robot.kinematics import ArmKinematics


PLAN_BASES = ("impedance", "nominal")  # what a policy's action is added to (policy.json base_controller)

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
    """The `rl` entry of evaluate/controllers.py.
    The policy's action is added to its base (policy.json `base_controller`: "impedance" for a
    residual, "nominal" for direct actions)."""
    path = policy if policy is not None else default_policy_path()
    _, meta = resolve_policy(path)
    base = json.loads(meta.read_text()).get("base_controller")
    if base not in PLAN_BASES:
        raise SpacecrawlError(f"{meta.parent} was exported by an older spacecrawl whose policies act about an IK "
                              f"reference (base_controller {base!r}); retrain it with spacecrawl train")
    return ResidualPolicyController(path)


def make_paper_controller(policy: str | Path | None = None, **options):
    """The paper's formulation (direct joint targets + thrust): the shipped `rl-paper` policy, or
    `policy`."""
    ctrl = make_policy_controller(policy=policy if policy is not None else paper_policy_path(), **options)
    ctrl.name = "rl-paper"
    return ctrl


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

    kind = meta.get("base_controller", "impedance")
    if kind == "nominal" and meta.get("nominal_gate") != "base":  # exported before the nominal base took [env.base]'s gate
        return make_base(kind, None)
    return make_base(kind, LeadOptions.from_json(meta.get("base", {})))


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


def load_policy(policy_path: str | Path, n_threads: int = 1) -> tuple[dict, torch.nn.Module]:
    """policy.json's metadata and the network (rebuilt from plain tensors), for inference on n_threads."""
    from spacecrawl.learn.policy_file import load_net

    pt, meta_path = resolve_policy(policy_path)
    torch.set_num_threads(n_threads)
    meta = json.loads(meta_path.read_text())
    net = load_net(pt, meta.get("network"))
    if (net.obs_size, net.action_size) != (meta["obs_size"], meta["action_size"]):
        raise SpacecrawlError(f"{pt}: network maps {net.obs_size} -> {net.action_size}, policy.json says "
                              f"{meta['obs_size']} -> {meta['action_size']}")
    return meta, net


def check_robot(meta: dict, desc) -> None:
    """One-line error when the policy was trained for a robot of other observation/action sizes."""
    from spacecrawl.learn.residual import body_action_size

    body = body_action_size(meta.get("body_action_scale", (0.0, 0.0)))
    want = obs_size(desc.n_arms, desc.n_arms * desc.n_joints, len(meta["preview_s"]), body)
    if want != meta["obs_size"] or desc.action_size + body != meta["action_size"]:
        raise SpacecrawlError(f"policy was trained for robot '{meta['robot']}' (obs {meta['obs_size']}, "
                              f"action {meta['action_size']}); this robot needs obs {want}, "
                              f"action {desc.action_size + body}")


class ResidualPolicyController:
    """The learned controller of learn/residual.py: impedance baseline + policy residual.

    Training (learn/env.py) and this controller call the same `observation` and `compose`;
    the plan is indexed by the control step (the harness feeds it at 50 Hz, sample k at t_k)."""

    name = "rl"

    def __init__(self, policy_path: str | Path, n_threads: int = 1):
        self.meta, self.net = load_policy(policy_path, n_threads)
        self.base = base_controller(self.meta)

    def reset(self, sim, plan) -> None:
        from spacecrawl.learn.residual import ResidualSpec, joint_vectors
        from spacecrawl.plan.bank import PlanBank

        desc, m = sim.desc, self.meta
        self.zeta, self.n_dof, self.n = desc.n_arms, desc.n_arms * desc.n_joints, sim.n
        check_robot(m, desc)
        if plan is None:
            raise SpacecrawlError("the residual policy tracks a plan; none was given")
        self.surface = sim.surface
        self.bank = PlanBank.of(plan)
        self.spec = ResidualSpec(m["joint_action_scale"], m["thrust_action_scale"],
                                 tuple(int(round(p * m["policy_hz"])) for p in m["preview_s"]),
                                 tuple(m.get("body_action_scale", (0.0, 0.0))))
        self.q_nominal, self.lower, self.upper = joint_vectors(desc)
        self.prev_action = np.zeros((self.n, m["action_size"]))
        self.kin = ArmKinematics(sim.model, desc) if self.spec.body_actions else None
        self.base.reset(sim, plan)

    def switch_plan(self, plan) -> None:
        from spacecrawl.plan.bank import PlanBank

        self.bank = PlanBank.of(plan)
        self.base.switch_plan(plan)

    def act(self, state: RobotState, targets: Targets) -> Command:
        from spacecrawl.learn.residual import body_map, compose, obs_state, observation

        base = self.base.act(state, targets)
        t = self.bank.complete(targets)  # each robot's plan and sample
        obs = observation(obs_state(state), self.bank, t.plan_id, t.k, self.spec, base, self.q_nominal,
                          self.prev_action, self.surface)
        with torch.inference_mode():
            a = self.net(obs).numpy().astype(float)
        a = np.clip(a, -self.meta["action_clip"], self.meta["action_clip"])
        self.prev_action = a
        body = body_map(self.kin, base.joint_targets, state.docked) if self.spec.body_actions else None
        return compose(base, a, self.spec, self.lower, self.upper, body)
