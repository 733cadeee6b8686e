"""Per-run domain randomization and observation noise of the paper's Appendix A.3: the one module
for training (learn/plan_env.py, from a training config's [env.randomization] and [env.noise]) and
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

from dataclasses import dataclass

import numpy as np

from spacecrawl.frames import matrix_to_quat, quat_to_matrix
from spacecrawl.control.interface import RobotState
from spacecrawl.robot.description import RobotDescription


@dataclass(frozen=True)
class NoiseConfig:  # uniform U(-v, v) on what a controller observes (A.3)
    base_pos: float = 0.025  # m
    base_rot: float = 0.02  # rad, per axis of a small rotation
    lin_vel: float = 0.05  # m/s
    ang_vel: float = 0.05  # rad/s
    joint_pos: float = 0.02  # rad
    joint_vel: float = 0.1  # rad/s


@dataclass(frozen=True)
class Randomization:
    base_pos: tuple[float, float, float] = (0.2, 0.2, 0.2)  # m, half-width of the initial body offset per axis
    joint_pos: float = 0.1  # rad, initial joint offsets U(-v, v)
    joint_scale: float = 0.0  # relative joint spread q_nominal * U(-v, v) (§5.1.2's +-25 %: 0.25), 0 = off
    mass_frac: float = 0.1  # relative system-mass change
    noise: NoiseConfig = NoiseConfig()  # observation noise


PAPER_A3 = Randomization()


@dataclass(frozen=True)
class RunPerturbation:
    """The draws of one run: applied once at reset (offsets, mass) and at every step (noise)."""

    base_offset: np.ndarray  # (3,) m
    joint_offset: np.ndarray  # (zeta*n,) rad
    mass_scale: float
    spec: Randomization | None  # None: no observation noise

    def robot(self, desc: RobotDescription) -> RobotDescription:
        if self.mass_scale == 1.0:
            return desc
        return desc.with_changes(total_mass=desc.total_mass * self.mass_scale)

    def observe(self, state: RobotState, rng: np.random.Generator, repeat: int = 1) -> RobotState:
        """The state a controller sees: the true state plus uniform sensor noise."""
        s = self.spec
        if s is None:
            return state
        N = state.base_pos.shape[0]

        def u(width, shape):
            return np.repeat(rng.uniform(-width, width, (shape[0] // repeat,) + shape[1:]), repeat, 0)

        # orientation noise as a small rotation vector of up to noise.base_rot per axis
        w = u(s.noise.base_rot, (N, 3))
        ang = np.linalg.norm(w, axis=-1, keepdims=True)
        axis = np.divide(w, ang, out=np.zeros_like(w), where=ang > 0)
        dq = np.concatenate([np.cos(ang / 2), axis * np.sin(ang / 2)], axis=-1)
        quat = matrix_to_quat(quat_to_matrix(dq) @ quat_to_matrix(state.base_quat))
        nq = state.joint_pos.shape[1]
        return RobotState(
            t=state.t, base_pos=state.base_pos + u(s.noise.base_pos, (N, 3)), base_quat=quat,
            base_lin_vel=state.base_lin_vel + u(s.noise.lin_vel, (N, 3)),
            base_ang_vel=state.base_ang_vel + u(s.noise.ang_vel, (N, 3)),
            joint_pos=state.joint_pos + u(s.noise.joint_pos, (N, nq)),
            joint_vel=state.joint_vel + u(s.noise.joint_vel, (N, nq)),
            ee_pos=state.ee_pos, ee_quat=state.ee_quat, docked=state.docked)


def draw(rng: np.random.Generator, n_joints_total: int, spec: Randomization | None,
         q_nominal: np.ndarray | None = None) -> RunPerturbation:
    """One run's perturbation; spec None gives the unperturbed run (reproducible numbers).
    q_nominal (n_joints_total,): the nominal joints that spec.joint_scale spreads (needed if > 0)."""
    if spec is None:
        return RunPerturbation(np.zeros(3), np.zeros(n_joints_total), 1.0, None)
    base = rng.uniform(-1.0, 1.0, 3) * np.asarray(spec.base_pos, float)
    joints = rng.uniform(-spec.joint_pos, spec.joint_pos, n_joints_total)
    if spec.joint_scale > 0.0:
        if q_nominal is None:
            raise ValueError("a joint_scale randomization needs the nominal joints")
        joints = joints + np.asarray(q_nominal, float) * rng.uniform(-spec.joint_scale, spec.joint_scale,
                                                                    n_joints_total)
    return RunPerturbation(base_offset=base, joint_offset=joints,
                           mass_scale=1.0 + rng.uniform(-spec.mass_frac, spec.mass_frac), spec=spec)
