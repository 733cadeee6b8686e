"""Left-right mirror symmetry of the robot, for rsl_rl's symmetry data augmentation.

The reference robot is its own mirror image across the body's x-z plane (M = diag(1, -1, 1)):
LF <-> RF and LH <-> RH, with some joints turning the other way. A transition mirrored through M
is a transition of the mirrored plan, with the same reward (every reward term is a norm or a
log-norm of mirrored quantities), so PPO may learn from both: rsl_rl's `Symmetry` extension
appends the mirrored observation/action pairs to every mini-batch with the original advantages.
On 2 cores, where collection costs ~25x the update, that doubles the data for a few per cent of
the wall time.

How each observation entry mirrors (observations.build_obs is the layout):
- a vector v (positions, linear velocities, normals, forces): M v;
- a pseudovector w (angular velocity, rotation vector): -M w (reflections flip the sense of turn);
- an arm block: taken from the mirror arm; joints additionally times their sign `joint_signs`.

The arm pairing and joint signs are derived from the robot's own kinematics (`mirror_of`), not
written down, and a robot that is not mirror-symmetric is refused with a clear error.
"""

from __future__ import annotations

import itertools
from typing import Callable

import numpy as np
import torch

from spacecrawl.errors import SpacecrawlError
from spacecrawl.robot.kinematics import NumpyArmKinematics as ArmKinematics
from spacecrawl.robot.description import RobotDescription

M = np.array([1.0, -1.0, 1.0])  # the mirror (body x-z plane), as a diagonal


def mirror_of(desc: RobotDescription, tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """(arm permutation (zeta,), joint signs (nj,)): arm i's mirror image is arm perm[i] at joint
    angles signs * q, i.e. FK_perm[i](signs * q) = M FK_i(q) for EE position and face normal."""
    kin = ArmKinematics(desc)
    pos = np.array([m.position for m in desc.mounts])
    perm = np.array([int(np.argmin(np.linalg.norm(pos - p * M, axis=-1))) for p in pos])
    if not np.allclose(pos[perm], pos * M, atol=tol):
        raise SpacecrawlError(f"robot {desc.name!r} has no left-right mirror symmetry (arm mounts)")
    rng = np.random.default_rng(0)
    q = rng.uniform(-1.5, 1.5, (8, kin.zeta, kin.nj))
    ee, n, axes, _ = kin.forward(q)
    for signs in itertools.product((1.0, -1.0), repeat=kin.nj):
        s = np.array(signs)
        ee_m, n_m, axes_m, _ = kin.forward((q * s)[:, perm])
        # a rotation by s*theta about the mirror arm's joint axis is the mirror of one by theta
        # about this arm's: axis_m = -s M axis (this also fixes the sign of a roll about the tool
        # axis, which moves neither the EE nor its face normal)
        if (np.allclose(ee_m[:, perm], ee * M, atol=tol) and np.allclose(n_m[:, perm], n * M, atol=tol)
                and np.allclose(axes_m[:, perm], -s[:, None] * axes * M, atol=tol)):
            flip = s < 0
            if not np.allclose(kin.q_nominal * s, kin.q_nominal) or not np.allclose(kin.lower[flip], -kin.upper[flip]):
                raise SpacecrawlError(f"robot {desc.name!r}: the mirror does not map the nominal joints or "
                                      "joint ranges onto themselves")
            return perm, s
    raise SpacecrawlError(f"robot {desc.name!r} has no left-right mirror symmetry (arm kinematics)")


class _Layout:
    """Builds the index permutation and sign of a flat observation, block by block."""

    def __init__(self, perm: np.ndarray, signs: np.ndarray):
        self.perm, self.signs, self.zeta, self.nj = perm, signs, len(perm), len(signs)
        self.index: list[np.ndarray] = []
        self.sign: list[np.ndarray] = []
        self.size = 0

    def _add(self, index: np.ndarray, sign: np.ndarray) -> None:
        self.index.append(self.size + index)
        self.sign.append(sign)
        self.size += len(index)

    def scalar(self, k: int = 1) -> "_Layout":
        self._add(np.arange(k), np.ones(k))
        return self

    def vector(self) -> "_Layout":
        self._add(np.arange(3), M.copy())
        return self

    def pseudo(self) -> "_Layout":
        self._add(np.arange(3), -M)
        return self

    def per_arm(self, width: int, sign: np.ndarray) -> "_Layout":
        """zeta blocks of `width`: block i of the mirror is block perm[i], times `sign`."""
        idx = (self.perm[:, None] * width + np.arange(width)[None]).ravel()
        self._add(idx, np.tile(sign, self.zeta))
        return self

    def arm_vectors(self) -> "_Layout":
        return self.per_arm(3, M)

    def arm_scalars(self) -> "_Layout":
        return self.per_arm(1, np.ones(1))

    def joints(self) -> "_Layout":
        return self.per_arm(self.nj, self.signs)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        return np.concatenate(self.index), np.concatenate(self.sign)


def observation_mirror(desc: RobotDescription, n_preview: int, critic: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(index, sign) with mirrored_obs = obs[..., index] * sign for the layout of
    observations.build_obs (critic=True: plus observations.obs_groups' privileged state)."""
    perm, signs = mirror_of(desc)
    L = _Layout(perm, signs)
    L.vector().scalar()  # surface normal, height
    L.vector().pseudo()  # linear, angular velocity
    L.vector().pseudo()  # body position error, rotation error
    L.joints().joints()  # q - q_nominal, qdot
    L.joints().vector()  # previous action: joints, thrust
    L.arm_vectors().arm_vectors().arm_vectors()  # EE positions, face normals, EE position errors
    L.arm_scalars().arm_scalars()  # target contacts, docks
    L.joints()  # q_ref - q
    for _ in range(n_preview):
        L.vector().arm_vectors().arm_scalars()
    L.vector().vector()  # target body velocity, thrust feed-forward
    if critic:
        L.scalar().arm_scalars()  # mass scale, dock forces
    return L.arrays()


def action_mirror(desc: RobotDescription) -> tuple[np.ndarray, np.ndarray]:
    perm, signs = mirror_of(desc)
    return _Layout(perm, signs).joints().vector().arrays()


def augmentation(desc: RobotDescription, n_preview: int) -> Callable:
    """rsl_rl `data_augmentation_func(env, obs, actions)`: the batch followed by its mirror image."""
    as_t = lambda m: (torch.as_tensor(m[0]), torch.as_tensor(m[1], dtype=torch.float32))  # noqa: E731
    maps = {"policy": as_t(observation_mirror(desc, n_preview)),
            "critic": as_t(observation_mirror(desc, n_preview, True))}
    a_idx, a_sign = as_t(action_mirror(desc))

    def mirror(x: torch.Tensor, idx: torch.Tensor, sign: torch.Tensor) -> torch.Tensor:
        return x[..., idx] * sign.to(x.dtype)

    def func(env=None, obs=None, actions=None):
        obs_out = act_out = None
        if obs is not None:
            for key in obs.keys():
                if key not in maps:
                    raise SpacecrawlError(f"symmetry: no mirror for observation group {key!r}")
            mirrored = obs.clone()
            for key, (idx, sign) in maps.items():
                if key in obs.keys():
                    mirrored[key] = mirror(obs[key], idx, sign)
            obs_out = torch.cat([obs, mirrored], dim=0)
        if actions is not None:
            act_out = torch.cat([actions, mirror(actions, a_idx, a_sign)], dim=0)
        return obs_out, act_out

    return func
