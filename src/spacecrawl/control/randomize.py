"""Per-run domain randomization and observation noise of the paper's Appendix A.3: the one module
for training (learn/env.py, from a training config's [env.randomization] and [env.noise]) and
`track --randomize` (the A.3 values, PAPER_A3).

Tables A.3: initial body position U(-0.2, 0.2) m per axis, initial joint positions U(-0.1, 0.1) rad,
system mass U(-10 %, +10 %); observation noise on body position U(±0.025) m, orientation U(±0.02) rad,
linear velocity U(±0.05) m/s, angular velocity U(±0.05) rad/s, joints U(±0.02) rad, joint rates
U(±0.1) rad/s. The mass change goes to the body (it is the fuel that varies, paper §5.1), so the arm
links keep the masses of Appendix A.1. With arms docked at the start, the body offset is halved (up
to four times) until the docked arms can still reach their planned anchors (evaluate/runner.py,
`initial_pose`); the offset actually applied is saved as `initial_base_offset` in tracking.npz.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
import torch

from spacecrawl.control.interface import RobotState
from spacecrawl.geometry.tensors import quat_multiply


@dataclass(frozen=True)
class NoiseConfig:  # uniform U(-v, v) on what a controller observes (A.3)
    base_pos: float = 0.025  # m
    base_rot: float = 0.02  # rad, per axis of a small rotation
    lin_vel: float = 0.05  # m/s
    ang_vel: float = 0.05  # rad/s
    joint_pos: float = 0.02  # rad
    joint_vel: float = 0.1  # rad/s


@dataclass(frozen=True)
class Randomization:  # a training config's [env.randomization], with [env.noise] as `noise`
    init_body_pos: tuple[float, float, float] = (0.2, 0.2, 0.2)  # m, half-width of the initial body offset per axis
    init_joint: float = 0.1  # rad, initial joint offsets U(-v, v)
    init_joint_scale: float = 0.0  # relative joint spread q_nominal * U(-v, v) (§5.1.2's +-25 %: 0.25), 0 = off
    mass: float = 0.1  # relative system-mass change U(-v, v)
    # training: draw each world's mass once, at the start of the run, instead of at every episode
    # (the mass-derived constants are then recomputed once; on MJWarp that runs for every world at
    # once and costs about one policy step). A tracking run is one episode: it draws once either way.
    mass_per_world: bool = False
    noise: NoiseConfig = NoiseConfig()  # observation noise


PAPER_A3 = Randomization()


@dataclass(frozen=True)
class RunPerturbation:
    """The draws of one run: applied once at reset (offsets, mass) and at every step (noise)."""

    base_offset: np.ndarray  # (3,) m
    joint_offset: np.ndarray  # (zeta*n,) rad
    mass_scale: float
    spec: Randomization | None  # None: no observation noise

    def observe(self, state: RobotState, rng: np.random.Generator, repeat: int = 1) -> RobotState:
        """The state a controller sees: the true state plus uniform sensor noise (NumPy draws)."""
        s = self.spec
        if s is None:
            return state

        def u(width, shape):
            return torch.from_numpy(np.repeat(rng.uniform(-width, width, (shape[0] // repeat,) + shape[1:]), repeat, 0))

        noisy = add_noise(_tensor_state(state), s.noise, u)
        f = lambda x: x.numpy()  # noqa: E731
        return RobotState(t=state.t, base_pos=f(noisy.base_pos), base_quat=f(noisy.base_quat),
                          base_lin_vel=f(noisy.base_lin_vel), base_ang_vel=f(noisy.base_ang_vel),
                          joint_pos=f(noisy.joint_pos), joint_vel=f(noisy.joint_vel), ee_pos=state.ee_pos,
                          ee_quat=state.ee_quat, docked=state.docked)


def _tensor_state(state: RobotState) -> RobotState:
    T = torch.as_tensor
    return RobotState(state.t, T(state.base_pos), T(state.base_quat), T(state.base_lin_vel), T(state.base_ang_vel),
                      T(state.joint_pos), T(state.joint_vel), state.ee_pos, state.ee_quat, state.docked)


def add_noise(state: RobotState, noise: NoiseConfig, uniform: Callable[[float, tuple], torch.Tensor]) -> RobotState:
    """The A.3 sensor noise on a state of tensors: `uniform(width, shape)` draws U(-width, width)
    (NumPy draws for `track --randomize`, a torch generator on the device in training). The
    orientation noise is a small rotation of up to noise.base_rot per axis, applied in O."""
    N, nq = state.base_pos.shape[0], state.joint_pos.shape[1]
    F = lambda x: x.to(device=state.base_pos.device, dtype=state.base_pos.dtype)  # noqa: E731
    w = F(uniform(noise.base_rot, (N, 3)))
    ang = torch.linalg.norm(w, dim=-1, keepdim=True)
    axis = torch.where(ang > 0, w / torch.clamp(ang, min=1e-300), 0.0)
    dq = torch.cat([torch.cos(ang / 2), axis * torch.sin(ang / 2)], -1)
    quat = quat_multiply(dq, state.base_quat)
    quat = quat * torch.where(quat[..., :1] < 0, -1.0, 1.0)  # w >= 0, as frames.matrix_to_quat
    return replace(state, base_pos=state.base_pos + F(uniform(noise.base_pos, (N, 3))), base_quat=quat,
                   base_lin_vel=state.base_lin_vel + F(uniform(noise.lin_vel, (N, 3))),
                   base_ang_vel=state.base_ang_vel + F(uniform(noise.ang_vel, (N, 3))),
                   joint_pos=state.joint_pos + F(uniform(noise.joint_pos, (N, nq))),
                   joint_vel=state.joint_vel + F(uniform(noise.joint_vel, (N, nq))))


def draw(rng: np.random.Generator, n_joints_total: int, spec: Randomization | None,
         q_nominal: np.ndarray | None = None) -> RunPerturbation:
    """One run's perturbation; spec None gives the unperturbed run (reproducible numbers).
    q_nominal (n_joints_total,): the nominal joints that spec.init_joint_scale spreads (needed if > 0)."""
    if spec is None:
        return RunPerturbation(np.zeros(3), np.zeros(n_joints_total), 1.0, None)
    base = rng.uniform(-1.0, 1.0, 3) * np.asarray(spec.init_body_pos, float)
    joints = rng.uniform(-spec.init_joint, spec.init_joint, n_joints_total)
    if spec.init_joint_scale > 0.0:
        if q_nominal is None:
            raise ValueError("a joint_scale randomization needs the nominal joints")
        joints = joints + np.asarray(q_nominal, float) * rng.uniform(-spec.init_joint_scale, spec.init_joint_scale,
                                                                    n_joints_total)
    return RunPerturbation(base_offset=base, joint_offset=joints,
                           mass_scale=1.0 + rng.uniform(-spec.mass, spec.mass), spec=spec)
