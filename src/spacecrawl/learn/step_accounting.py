"""What both training environments (env.py, plan_env.py) do after a physics step, written once:
the tracking errors against the targets the step aimed for, the reward inputs, the per-step
log, and the per-episode sums reported when episodes end."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spacecrawl.frames import quat_to_matrix
from spacecrawl.learn import rewards as R
from spacecrawl.learn.observations import rotvec, surface_normal
from spacecrawl.learn.targets import TargetSample


@dataclass
class Tracking:
    body_err: np.ndarray  # (N,) m
    rot_err: np.ndarray  # (N,) rad
    ee_err: np.ndarray  # (N, zeta) m
    ee_rot_err: np.ndarray  # (N, zeta) rad


def tracking(sim, target: TargetSample, surface) -> Tracking:
    pos, Rm = sim.base_pos, sim.base_rotation
    normal = quat_to_matrix(sim.ee_quat)[..., :, 2]
    want = -surface_normal(surface, target.ee_pos[..., 0], target.ee_pos[..., 1])
    return Tracking(body_err=np.linalg.norm(target.base_pos - pos, axis=-1),
                    rot_err=np.linalg.norm(rotvec(target.base_rot @ Rm.swapaxes(-1, -2)), axis=-1),
                    ee_err=np.linalg.norm(target.ee_pos - sim.ee_pos, axis=-1),
                    ee_rot_err=np.arccos(np.clip((normal * want).sum(-1), -1.0, 1.0)))


class StepAccounting:
    """Rewards, logs and episode means of N environments; `prev_*` hold last step's rates."""

    def __init__(self, n_envs: int, n_dof: int, weights: dict[str, float], epsilon: float, dt: float,
                 clip: dict[str, float] | None = None):
        self.n, self.weights, self.epsilon, self.dt = n_envs, dict(weights), epsilon, dt
        self.clip = dict(clip or {})
        self.prev_joint_vel = np.zeros((n_envs, n_dof))
        self.prev_lin_vel = np.zeros((n_envs, 3))
        self.prev_ang_vel = np.zeros((n_envs, 3))
        self.sums: dict[str, np.ndarray] = {}
        self.body_err = np.zeros(n_envs)
        self.ee_err = np.zeros(n_envs)
        self.ret = np.zeros(n_envs)
        self.steps = np.zeros(n_envs, dtype=int)

    def reset(self, ids) -> None:
        self.prev_joint_vel[ids] = self.prev_lin_vel[ids] = self.prev_ang_vel[ids] = 0.0
        for v in self.sums.values():
            v[ids] = 0.0
        self.body_err[ids] = self.ee_err[ids] = self.ret[ids] = 0.0
        self.steps[ids] = 0

    def reward(self, sim, tr: Tracking, ev, joint_torque: np.ndarray, joint_target: np.ndarray,
               prev_joint_target: np.ndarray, thrust: np.ndarray,
               action: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The reward table (learn/rewards.py) at the state after the step; accumulates the episode."""
        qd, v, w = sim.joint_vel, sim.base_lin_vel, sim.base_ang_vel
        inputs = R.RewardInputs(
            body_pos_err=tr.body_err, body_rot_err=tr.rot_err, ee_pos_err=tr.ee_err, ee_rot_err=tr.ee_rot_err,
            joint_vel=qd, joint_torque=joint_torque, joint_acc=(qd - self.prev_joint_vel) / self.dt,
            base_lin_acc=(v - self.prev_lin_vel) / self.dt, base_ang_acc=(w - self.prev_ang_vel) / self.dt,
            joint_target=joint_target, prev_joint_target=prev_joint_target, thrust=thrust,
            link_contacts=ev.link_contacts, body_collision=ev.body_collision, dock_broken=ev.dock_broken,
            dock_engaged=ev.dock_engaged, action=action, n_arms=sim.zeta, epsilon=self.epsilon, dt=self.dt)
        reward, terms = R.compute(inputs, self.weights, self.dt, self.clip)
        self.prev_joint_vel, self.prev_lin_vel, self.prev_ang_vel = qd, v, w
        for k, val in terms.items():
            self.sums.setdefault(k, np.zeros(self.n))[:] += val
        self.body_err += tr.body_err
        self.ee_err += tr.ee_err.mean(-1)
        self.ret += reward
        self.steps += 1
        return reward, terms

    @staticmethod
    def log(sim, tr: Tracking, terms: dict[str, np.ndarray], ev, terminated: np.ndarray) -> dict[str, float]:
        out = {f"/reward/{k}": float(v.mean()) for k, v in terms.items()}
        out.update({"/track/body_err": float(tr.body_err.mean()), "/track/ee_err": float(tr.ee_err.mean()),
                    "/track/rot_err": float(tr.rot_err.mean()), "/events/body_collision": float(terminated.mean()),
                    "/events/dock_broken": float(ev.dock_broken.any(-1).mean()),
                    "/events/docked": float(sim.docked.mean())})
        return out

    def episode(self, ids: np.ndarray) -> dict[str, np.ndarray]:
        """Means of the episodes that end now (envs `ids`), for the progress line and curriculum."""
        steps = np.maximum(self.steps[ids], 1)
        return {"body_err": self.body_err[ids] / steps, "ee_err": self.ee_err[ids] / steps,
                "return": self.ret[ids].copy(), "length_s": steps * self.dt,
                **{f"reward/{k}": v[ids] / steps for k, v in self.sums.items()}}
