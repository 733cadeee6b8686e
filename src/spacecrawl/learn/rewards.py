"""The reward as a table of named terms (paper §4: R = R_task + R_norm + R_pen).

Each term is written once, as a function of a `RewardInputs` snapshot, and returns its raw
per-environment value; `compute` multiplies it by its weight from config (Appendix A.2) and by
the policy step dt (as Isaac Lab's reward manager, the paper's stack, does, so that weights
are per second), and returns every weighted term for logging as `reward/<name>`.

The terms are torch, so that the reward is computed where the simulation runs (the warp backend's
GPU); NumPy inputs are taken as CPU tensors.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Callable, Mapping

import numpy as np
import torch


@dataclass
class RewardInputs:
    body_pos_err: torch.Tensor  # (N,) m, |d_b* - d_b|
    body_rot_err: torch.Tensor  # (N,) rad, |Psi| (axis-angle of R* R^T)
    ee_pos_err: torch.Tensor  # (N, zeta) m
    ee_rot_err: torch.Tensor  # (N, zeta) rad, docking-face normal vs its target (the pad is round)
    joint_vel: torch.Tensor  # (N, zeta*n)
    joint_torque: torch.Tensor  # (N, zeta*n) actuator torques
    joint_acc: torch.Tensor  # (N, zeta*n)
    base_lin_acc: torch.Tensor  # (N, 3)
    base_ang_acc: torch.Tensor  # (N, 3)
    joint_target: torch.Tensor  # (N, zeta*n) q*_t
    prev_joint_target: torch.Tensor  # (N, zeta*n) q*_{t-1}
    thrust: torch.Tensor  # (N, 3) N, commanded
    link_contacts: torch.Tensor  # (N,) arm links touching anything
    body_collision: torch.Tensor  # (N,) bool
    dock_broken: torch.Tensor  # (N, zeta) bool
    dock_engaged: torch.Tensor  # (N, zeta) bool: docks that engaged in this step
    action: torch.Tensor  # (N, A) the policy's action (clipped, unscaled)
    n_arms: int
    epsilon: float
    dt: float  # s, the policy step

    def __post_init__(self):  # NumPy arrays become CPU tensors (without a copy where they can)
        for k, v in vars(self).items():
            if isinstance(v, np.ndarray):
                setattr(self, k, torch.as_tensor(v))


def _log_err(e: torch.Tensor, eps: float) -> torch.Tensor:
    return -torch.log(e + eps)


def body_pos(r: RewardInputs) -> torch.Tensor:
    return _log_err(r.body_pos_err, r.epsilon)


def body_rot(r: RewardInputs) -> torch.Tensor:
    return _log_err(r.body_rot_err, r.epsilon)


def ee_pos(r: RewardInputs) -> torch.Tensor:
    return _log_err(r.ee_pos_err, r.epsilon).sum(-1)


def ee_rot(r: RewardInputs) -> torch.Tensor:
    return _log_err(r.ee_rot_err, r.epsilon).sum(-1)


def joint_power(r: RewardInputs) -> torch.Tensor:
    """sum over arms of (qdot_i . tau_i)^2."""
    p = (r.joint_vel * r.joint_torque).reshape(len(r.joint_vel), r.n_arms, -1).sum(-1)
    return (p * p).sum(-1)


def joint_acc(r: RewardInputs) -> torch.Tensor:
    return (r.joint_acc ** 2).sum(-1)


def body_acc(r: RewardInputs) -> torch.Tensor:
    return torch.linalg.norm(r.base_lin_acc, dim=-1) + torch.linalg.norm(r.base_ang_acc, dim=-1)


def action_rate(r: RewardInputs) -> torch.Tensor:
    return ((r.joint_target - r.prev_joint_target) ** 2).sum(-1)


def thrust(r: RewardInputs) -> torch.Tensor:
    return torch.linalg.norm(r.thrust, dim=-1)


def link_contact(r: RewardInputs) -> torch.Tensor:
    return r.link_contacts.to(r.body_pos_err.dtype)


def body_collision(r: RewardInputs) -> torch.Tensor:
    return r.body_collision.to(r.body_pos_err.dtype)


def dock_break(r: RewardInputs) -> torch.Tensor:
    """Not in the paper: a dock torn away (deployment's failure criterion). Weight 0 = paper."""
    return r.dock_broken.sum(-1).to(r.body_pos_err.dtype)


def landing(r: RewardInputs) -> torch.Tensor:
    """Not in the paper: the EE's distance to its target at the step its dock engages, paid once
    (divided by dt, so the weight is per metre of landing error, not per second). A docked EE holds
    that error for its whole stance phase, seconds beyond the horizon over which the per-step ee_pos
    term credits the actions of the approach; this puts the price where the landing is decided.
    Weight 0 = paper."""
    return (r.ee_pos_err * r.dock_engaged).sum(-1) / r.dt


def action_norm(r: RewardInputs) -> torch.Tensor:
    """Not in the paper: |a|^2. For a residual policy it prices moving away from the base
    controller, so that the residual stays where it pays for itself. Weight 0 = paper."""
    return (r.action ** 2).sum(-1)


@dataclass(frozen=True)
class Term:
    fn: Callable[[RewardInputs], torch.Tensor]
    weight: float  # the default weight, per second: Appendix A.2's, or 0 (off, as in the paper) for ours


# The one table of reward terms: a config's [env.rewards] names only the weights it changes.
# A.2's w_body and w_ee are split into equal position and orientation halves.
TERMS: dict[str, Term] = {
    "body_pos": Term(body_pos, 20.0), "body_rot": Term(body_rot, 20.0),
    "ee_pos": Term(ee_pos, 15.0), "ee_rot": Term(ee_rot, 15.0),
    "joint_power": Term(joint_power, -2.5e-2), "joint_acc": Term(joint_acc, -1e-6),
    "body_acc": Term(body_acc, -1e-2), "action_rate": Term(action_rate, -1e-2), "thrust": Term(thrust, -1e-2),
    "link_contact": Term(link_contact, -1.0), "body_collision": Term(body_collision, -200.0),
    "dock_break": Term(dock_break, 0.0), "landing": Term(landing, 0.0), "action_norm": Term(action_norm, 0.0),
}
DEFAULT_WEIGHTS: Mapping[str, float] = MappingProxyType({name: t.weight for name, t in TERMS.items()})


def compute(r: RewardInputs, weights: dict[str, float], dt: float,
            clip: dict[str, float] | None = None) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Total reward (N,) and each weighted term (N,) (terms with weight 0 are skipped).

    `clip` bounds a term's weighted per-step value to +-clip[name]. Why: squared penalties such as
    joint_power are heavy-tailed (a dock engaging or a randomized start gives single steps of -350
    against a per-step tracking reward of ~14 with a spread of ~1); those steps dominate the
    normalized advantages and the value loss and drown the tracking signal PPO should follow."""
    terms = {name: weights[name] * dt * TERMS[name].fn(r) for name in TERMS if weights.get(name, 0.0) != 0.0}
    for name, c in (clip or {}).items():
        if name in terms:
            terms[name] = torch.clamp(terms[name], -c, c)
    total = torch.stack(list(terms.values())).sum(0) if terms else torch.zeros_like(r.body_pos_err)
    return total, terms

