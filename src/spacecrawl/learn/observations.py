"""The policy's observation, built by one function for training (env.py) and deployment
(learn/controller.py), so the two cannot drift apart.

Paper Table "Policy Observations" and how each entry appears here (all vectors in the body frame,
which makes the policy invariant to where on the hull it stands and which way it faces):

| paper                         | here                                                           | size |
|-------------------------------|----------------------------------------------------------------|------|
| d_b, phi_b (base pose)        | surface normal in the body frame; body height above surface     | 3+1  |
| v_b, omega_b                  | base linear and angular velocity                               | 3+3  |
| d_b*, phi_b* (desired pose)   | base position error d_b* - d_b; rotation error (axis-angle)    | 3+3  |
| q, qdot                       | q - q_nominal, qdot                                            | 24+24|
| a_{t-1}                       | previous action (raw, clipped; + 6 with the body action)       | 27   |
| p_i (EE pose)                 | EE positions; docking-face normals                             | 12+12|
| p_i* (desired EE pose)        | EE position errors p_i* - p_i                                  | 12   |
| added: gait, docks            | target contact flags; dock engaged flags                       | 4+4  |
| added: base joint targets     | q_ref - q (the residual action's origin: the base's targets)   | 24   |
| added: preview (per offset)   | body and EE position errors to the targets delta s ahead;      | 19 each |
|                               | contact flags then                                             |      |
| added: target body velocity   | planned base velocity                                          | 3    |
| added: thrust feed-forward    | the thrust the residual thrust action is added to (body frame) | 3    |

"Desired" means the target for the state this action produces (time t + dt), which removes the
one-step lag the paper notes from feeding the current target.

`build_obs` is torch, so that training builds the observation on the simulator's device (the warp
backend's GPU); deployment passes NumPy arrays, taken as CPU tensors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from spacecrawl.geometry.tensors import rotation_vector
from spacecrawl.plan.targets import Targets
from spacecrawl.surface import Surface


@dataclass
class ObsState:
    """What a robot measures (after noise), in the target frame O."""

    base_pos: np.ndarray  # (N, 3)
    base_rot: np.ndarray  # (N, 3, 3) body -> O
    lin_vel: np.ndarray  # (N, 3)
    ang_vel: np.ndarray  # (N, 3)
    joint_pos: np.ndarray  # (N, zeta*n)
    joint_vel: np.ndarray  # (N, zeta*n)
    ee_pos: np.ndarray  # (N, zeta, 3)
    ee_normal: np.ndarray  # (N, zeta, 3) docking-face normals
    docked: np.ndarray  # (N, zeta)


def obs_size(zeta: int, n_dof: int, n_preview: int, body_actions: int = 0) -> int:
    return 3 + 1 + 6 + 6 + 2 * n_dof + (n_dof + 3 + body_actions) + 3 * zeta * 3 + 2 * zeta + n_dof + n_preview * (3 + 4 * zeta) + 3 + 3


def build_obs(s: ObsState, target: Targets, previews: list[Targets], q_ref, q_nominal, prev_action,
              surface: Surface, thrust_ff) -> torch.Tensor:
    """(N, obs_size) float32 observation (see the module table); torch tensors or NumPy arrays in,
    a tensor out (on the inputs' device)."""
    dev = s.base_pos.device if torch.is_tensor(s.base_pos) else torch.device("cpu")
    T = lambda x: torch.as_tensor(x, device=dev)  # noqa: E731
    F = lambda x: T(x).to(pos.dtype)  # noqa: E731
    pos, rot = T(s.base_pos), T(s.base_rot)
    RT = rot.transpose(-1, -2)

    def to_b(v) -> torch.Tensor:  # world vector(s) (N, 3) or (N, k, 3) -> body frame: R^T v as v^T R
        v = F(v)
        return (v[:, None, :] @ rot)[:, 0] if v.ndim == 2 else v @ rot

    n = len(pos)
    ee = F(s.ee_pos)
    up = surface.normals(pos[:, 0], pos[:, 1])
    height = pos[:, 2] - surface.height_torch(pos[:, 0], pos[:, 1])
    parts = [
        to_b(up), height[:, None],
        to_b(s.lin_vel), to_b(s.ang_vel),
        to_b(F(target.base_pos) - pos), rotation_vector(RT @ F(target.base_rot)),
        F(s.joint_pos) - F(q_nominal), F(s.joint_vel),
        F(prev_action),
        to_b(ee - pos[:, None]).reshape(n, -1), to_b(s.ee_normal).reshape(n, -1),
        to_b(F(target.ee_pos) - ee).reshape(n, -1),
        F(target.contact), F(s.docked),
        F(q_ref) - F(s.joint_pos),
    ]
    for p in previews:
        parts += [to_b(F(p.base_pos) - pos), to_b(F(p.ee_pos) - ee).reshape(n, -1), F(p.contact)]
    parts.append(to_b(target.base_vel))
    parts.append(F(thrust_ff).expand(n, 3))
    return torch.cat(parts, -1).to(torch.float32)


def obs_groups(actor: torch.Tensor, clean: torch.Tensor, mass_scale, dock_force_norm):
    """rsl_rl's observation groups: "policy" (what the robot measures, noisy) and "critic" (the
    noise-free observation plus privileged state: mass scale and dock hold forces / 100 N)."""
    from tensordict import TensorDict

    T = lambda x: torch.as_tensor(x, device=actor.device).to(torch.float32)  # noqa: E731
    priv = torch.cat([T(mass_scale)[:, None], T(dock_force_norm) / 100.0], -1)
    critic = torch.cat([clean, priv], -1)
    return TensorDict({"policy": actor, "critic": critic}, batch_size=[len(actor)])
