"""What the training environment (env.py) does after a physics step, written once:
the tracking errors against the targets the step aimed for, the reward inputs, the per-step
log, and the per-episode sums reported when episodes end. Torch tensors on the simulator's device
(`BatchSim.tensors()`, `step_tensors` events), so that the warp backend keeps them on the GPU."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch

from spacecrawl.learn import rewards as R
from spacecrawl.plan.targets import Targets
from spacecrawl.sim.engine import SimTensors, StepEvents
from spacecrawl.geometry.tensors import quat_to_matrix
from spacecrawl.plan.errors import StepErrors, step_errors


def tracking(st: SimTensors, target: Targets, surface) -> StepErrors:
    """Errors of the state `st` against `target` (tensors, or NumPy arrays taken as tensors):
    plan/errors.py, the definition the harness's metrics use."""
    T = lambda x: torch.as_tensor(x, device=st.base_pos.device).to(st.base_pos.dtype)  # noqa: E731
    return step_errors(st.base_pos, quat_to_matrix(st.base_quat), st.ee_pos, quat_to_matrix(st.ee_quat),
                       replace(target, base_pos=T(target.base_pos), base_rot=T(target.base_rot),
                               ee_pos=T(target.ee_pos)), surface)


class StepAccounting:
    """Rewards, logs and episode means of N environments; `prev_*` hold last step's rates."""

    def __init__(self, n_envs: int, n_dof: int, weights: dict[str, float], epsilon: float, dt: float,
                 clip: dict[str, float] | None = None, device: str | torch.device = "cpu",
                 dtype: torch.dtype = torch.float64):
        self.n, self.weights, self.epsilon, self.dt = n_envs, dict(weights), epsilon, dt
        self.clip = dict(clip or {})
        z = lambda *shape: torch.zeros(shape, dtype=dtype, device=device)  # noqa: E731
        self._z = z
        self.prev_joint_vel = z(n_envs, n_dof)
        self.prev_lin_vel = z(n_envs, 3)
        self.prev_ang_vel = z(n_envs, 3)
        self.sums: dict[str, torch.Tensor] = {}
        self.body_err = z(n_envs)
        self.ee_err = z(n_envs)
        self.ret = z(n_envs)
        self.steps = torch.zeros(n_envs, dtype=torch.long, device=device)

    def reset(self, ids) -> None:
        for a in (self.prev_joint_vel, self.prev_lin_vel, self.prev_ang_vel, self.body_err, self.ee_err, self.ret,
                  self.steps, *self.sums.values()):
            a[ids] = 0

    def reward(self, st: SimTensors, tr: StepErrors, ev: StepEvents, joint_target, prev_joint_target, thrust,
               action) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """The reward table (learn/rewards.py) at the state after the step; accumulates the episode."""
        T = lambda x: torch.as_tensor(x, device=st.base_pos.device).to(st.base_pos.dtype)  # noqa: E731
        qd, v, w = st.joint_vel, st.base_lin_vel, st.base_ang_vel
        inputs = R.RewardInputs(
            body_pos_err=tr.body_err, body_rot_err=tr.rot_err, ee_pos_err=tr.ee_err, ee_rot_err=tr.ee_rot_err,
            joint_vel=qd, joint_torque=st.joint_torque, joint_acc=(qd - self.prev_joint_vel) / self.dt,
            base_lin_acc=(v - self.prev_lin_vel) / self.dt, base_ang_acc=(w - self.prev_ang_vel) / self.dt,
            joint_target=T(joint_target), prev_joint_target=T(prev_joint_target), thrust=T(thrust),
            link_contacts=ev.link_contacts, body_collision=ev.body_collision, dock_broken=ev.dock_broken,
            dock_engaged=ev.dock_engaged, action=T(action), n_arms=ev.dock_broken.shape[-1], epsilon=self.epsilon,
            dt=self.dt)
        reward, terms = R.compute(inputs, self.weights, self.dt, self.clip)
        self.prev_joint_vel, self.prev_lin_vel, self.prev_ang_vel = qd, v, w
        for k, val in terms.items():
            self.sums.setdefault(k, self._z(self.n)).add_(val)
        self.body_err += tr.body_err
        self.ee_err += tr.ee_err.mean(-1)
        self.ret += reward
        self.steps += 1
        return reward, terms

    @staticmethod
    def log(st: SimTensors, tr: StepErrors, terms: dict[str, torch.Tensor], ev: StepEvents,
            terminated: torch.Tensor) -> dict[str, torch.Tensor]:
        """Per-step means (0-d tensors: read them once per iteration, not per step, on a GPU)."""
        f = lambda x: x.float().mean()  # noqa: E731
        out = {f"/reward/{k}": f(v) for k, v in terms.items()}
        out.update({"/track/body_err": f(tr.body_err), "/track/ee_err": f(tr.ee_err),
                    "/track/rot_err": f(tr.rot_err), "/events/body_collision": f(terminated),
                    "/events/dock_broken": f(ev.dock_broken.any(-1)), "/events/docked": f(st.docked)})
        return out

    def episode(self, ids) -> dict[str, np.ndarray]:
        """Means of the episodes that end now (envs `ids`), for the progress line and curriculum."""
        steps = torch.clamp(self.steps[ids], min=1)
        out = {"body_err": self.body_err[ids] / steps, "ee_err": self.ee_err[ids] / steps,
               "return": self.ret[ids], "length_s": steps * self.dt,
               **{f"reward/{k}": v[ids] / steps for k, v in self.sums.items()}}
        return {k: v.detach().cpu().numpy().astype(float) for k, v in out.items()}
