"""The RL tracking environment on the batched simulator, with rsl_rl's VecEnv contract.

Contract (rsl_rl 5.5.1 `VecEnv`):
- `get_observations() -> TensorDict` with groups "policy" (noisy, what the robot measures;
  size `observations.obs_size`) and "critic" (noise-free policy observation plus privileged
  state: mass scale and dock hold forces).
- `step(actions (N, 27))` -> (obs, rewards (N,), dones (N,), extras) with `extras["time_outs"]`
  (N,) for bootstrapping at the 15 s limit and `extras["log"]` (name -> float) holding the mean
  of every reward term as "/reward/<name>" and the tracking errors; `extras["episode"]` holds
  the finished episodes' means (errors, return) for the progress line and the curriculum.
- Environments that end are reset inside `step`; the returned observation is the new episode's.

Action (27): joint position targets = IK reference + joint_action_scale * a[:24] (clipped to
the joint ranges), thrust = feed-forward + thrust_action_scale * a[24:27] N per body axis, the
feed-forward being the plan's thrust or, for synthetic targets, mass x target acceleration. The IK reference puts
every EE on its target for the body at its target pose, so a zero action already crawls; the
policy learns the corrections (momentum coupling, docking, mismatch). Docks follow the targets'
gait every step through the one dock gate (control/docking.py): release at a
swing start, engage once the EE has reached its touchdown target (or 0.5 s late), so what the
policy learns about docking is what the plan-driven deployment does.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

from spacecrawl.control.interface import RobotState
from spacecrawl.control.randomize import add_noise
from spacecrawl.learn.config import EnvConfig
from spacecrawl.learn.curriculum import BodyRangeCurriculum
from spacecrawl.control.docking import DockGate
from spacecrawl.learn.step_accounting import StepAccounting, tracking
from spacecrawl.robot.kinematics import NumpyArmKinematics as ArmKinematics
from spacecrawl.learn.observations import (ObsState, build_obs, ik_targets, obs_groups, obs_size,
                                           thrust_reference)
from spacecrawl.learn.targets import CrawlTargets, TargetSample, thrust_feedforward
from spacecrawl.robot import RobotDescription, load_robot
from spacecrawl.frames import quat_to_matrix
from spacecrawl.sim.engine import BatchSim
from spacecrawl.surface import Surface

from spacecrawl.learn.residual import ACTION_CLIP  # noqa: E402  (one definition)


class SpaceCrawlEnv:
    """N robots tracking crawl targets; see the module docstring for the contract."""

    def __init__(self, cfg: EnvConfig, n_envs: int, desc: RobotDescription | None = None,
                 surface: Surface | None = None, n_threads: int = 1, seed: int = 0, device: str = "cpu",
                 backend: str = "mujoco", sim_device: str = "cpu"):
        self.cfg, self.device = cfg, device
        self.desc = desc or load_robot("reference")
        self.sim = BatchSim(self.desc, surface, n_envs=n_envs, n_threads=n_threads, backend=backend, device=sim_device)
        self.surface = self.sim.surface
        self.num_envs, self.n = n_envs, n_envs
        self.zeta, self.n_dof = self.sim.zeta, self.sim.n_arm_dof
        self.num_actions = self.desc.action_size
        self.dt = self.sim.dt
        self.max_episode_length = int(round(cfg.episode_s / self.dt))
        self.rng = np.random.default_rng(seed)
        self.kin = ArmKinematics(self.desc, self.sim.model)
        self.q_nominal = np.tile(self.kin.q_nominal, self.zeta)
        ee_nom, _, _, _ = self.kin.forward(self.kin.q_nominal[None, None].repeat(self.zeta, 1))
        self.targets = CrawlTargets(n_envs, ee_nom[0], self.surface, cfg.crawl, self.rng)
        self.curriculum = BodyRangeCurriculum(cfg.curriculum, cfg.crawl.max_body_range)
        self.dock_gate = DockGate(n_envs, self.zeta)
        # per-world body mass and inertia, NumPy views (this environment's math is NumPy: the C backend)
        self._mass = self.sim.model_field("body_mass").numpy()
        self._inertia = self.sim.model_field("body_inertia").numpy()
        self._mass0 = self._mass[0].copy()
        self._inertia0 = self._inertia[0].copy()
        self.mass_scale = np.ones(n_envs)

        N = n_envs
        self.t = np.zeros(N)
        self.episode_length_buf = torch.zeros(N, dtype=torch.long)
        self.prev_action = np.zeros((N, self.num_actions))
        self.joint_target = np.zeros((N, self.n_dof))
        self.q_ref = np.zeros((N, self.n_dof))
        self.acc = StepAccounting(N, self.n_dof, cfg.reward_weights, cfg.epsilon, self.dt, cfg.reward_clip)
        self.ep_range = np.zeros(N)  # the curriculum's body range each episode started with
        self._reset_envs(np.arange(N))
        # Desynchronize the first episodes so resets (and the curriculum's evidence) spread out.
        self.episode_length_buf[:] = torch.from_numpy(self.rng.integers(0, self.max_episode_length, N))
        self._obs = self._observe()

    # ------------------------------------------------------------------ targets and reference
    def _targets_ahead(self, ids: np.ndarray | None = None) -> tuple[TargetSample, list[TargetSample]]:
        """Targets for the state the next action produces (t + dt) and the previews after it."""
        ids = np.arange(self.n) if ids is None else ids
        t = self.t[ids] + self.dt
        return (self.targets.sample(t, ids), [self.targets.sample(t + d, ids) for d in self.cfg.preview_s])

    def _update_reference(self, target: TargetSample, iters: int, ids: np.ndarray | None = None) -> None:
        ids = np.arange(self.n) if ids is None else ids
        if self.cfg.reference_lead_s > 0:  # aim the PD ahead by its lag (about kd / kp)
            target = self.targets.sample(self.t[ids] + self.dt + self.cfg.reference_lead_s, ids)
        if not self.cfg.residual:
            self.q_ref[ids] = self.q_nominal
            return
        clean = self._measure(False) if self.cfg.reference_feedback else None
        if clean is not None:
            clean = ObsState(*(getattr(clean, f)[ids] for f in ObsState.__dataclass_fields__))
        ee_b, nrm_b = ik_targets(target, self.surface, clean)
        q0 = self.q_ref[ids].reshape(len(ids), self.zeta, -1)
        self.q_ref[ids] = self.kin.ik(q0, ee_b, nrm_b, iters=iters).reshape(len(ids), -1)

    # ------------------------------------------------------------------ reset
    def _reset_envs(self, ids: np.ndarray) -> None:
        if len(ids) == 0:
            return
        rz, n, sim = self.cfg.randomization, len(ids), self.sim
        # System mass +-10 % (fuel): scale the body (bus and tanks), inertia alike.
        self.mass_scale[ids] = 1.0 + self.rng.uniform(-rz.mass, rz.mass, n) * self.desc.total_mass / self._mass0[
            sim.body_id]
        self._mass[ids, sim.body_id] = self._mass0[sim.body_id] * self.mass_scale[ids]
        self._inertia[ids, sim.body_id] = self._inertia0[sim.body_id] * self.mass_scale[ids, None]
        sim.set_const(ids)

        qpos = np.tile(sim.q_nominal, (n, 1))
        qj = self.q_nominal * (1.0 + self.rng.uniform(-rz.init_joint_scale, rz.init_joint_scale, (n, self.n_dof)))
        qpos[:, sim.arm_qadr] = qj + self.rng.uniform(-rz.init_joint, rz.init_joint, (n, self.n_dof))
        qpos[:, 0:3] += self.rng.uniform(-1, 1, (n, 3)) * np.array(rz.init_body_pos)
        self.targets.approach[ids] = self.rng.uniform(size=n) < self.cfg.crawl.approach_share
        appr = self.targets.approach[ids]
        qpos[appr, 2] += self.cfg.crawl.approach_height
        # Joint noise varies the arm postures; for a docked start the feet are then put back on
        # the surface by IK (body frame = target frame at the reset pose, which is unrotated),
        # so that the randomized stance is one the robot could actually stand in.
        qa = qpos[:, sim.arm_qadr].reshape(n, self.zeta, -1)
        ee_b, _, _, _ = self.kin.forward(qa)
        base = qpos[:, None, 0:3]
        foot = ee_b + base
        ee_b[..., 2] = self.surface.height(foot[..., 0], foot[..., 1]) - base[..., 2]
        down = np.broadcast_to(np.array([0.0, 0.0, -1.0]), ee_b.shape)
        qs = self.kin.ik(qa, ee_b, down, iters=10).reshape(n, -1)
        land = qpos[:, sim.arm_qadr]
        land[~appr] = qs[~appr]
        qpos[:, sim.arm_qadr] = land
        sim.reset(ids, qpos=qpos)
        ee = sim.ee_pos[ids]
        gap = ee[..., 2] - self.surface.height(ee[..., 0], ee[..., 1])
        # No EE may start inside the surface (an IK miss): lift the body by the deepest penetration.
        lift = np.maximum(0.0, -gap.min(axis=1))
        qpos[:, 2] += lift
        docked = (gap + lift[:, None] <= self.desc.capture_distance) & ~appr[:, None]
        sim.reset(ids, qpos=qpos, docked=docked)

        ee = sim.ee_pos[ids]
        ee_surf = ee.copy()
        ee_surf[..., 2] = self.surface.height(ee[..., 0], ee[..., 1])
        self.targets.reset(ids, sim.base_pos[ids], self._yaw(sim.base_rotation[ids]), ee_surf,
                           self.curriculum.body_range, approach=appr)
        self.t[ids] = 0.0
        self.episode_length_buf[torch.from_numpy(ids)] = 0
        self.prev_action[ids] = 0.0
        self.joint_target[ids] = sim.joint_pos[ids]
        self.q_ref[ids] = sim.joint_pos[ids]
        self.acc.reset(ids)
        self.ep_range[ids] = self.curriculum.body_range
        target, _ = self._targets_ahead(ids)
        self.dock_gate.reset(ids, sim.docked[ids])
        self._update_reference(target, 10, ids)  # converge from the reset pose

    @staticmethod
    def _yaw(Rm: np.ndarray) -> np.ndarray:
        return np.arctan2(Rm[:, 1, 0], Rm[:, 0, 0])

    # ------------------------------------------------------------------ observation
    def _measure(self, noisy: bool) -> ObsState:
        """What the robot measures: the A.3 sensor noise of control/randomize.py (the one noise
        model) when noisy; EE positions follow the noisy base estimate (they come from it and the joints)."""
        sim = self.sim
        pos, quat = sim.base_pos, sim.base_quat
        v, w, q, qd = sim.base_lin_vel, sim.base_ang_vel, sim.joint_pos, sim.joint_vel
        ee = sim.ee_pos
        normal = quat_to_matrix(sim.ee_quat)[..., :, 2]
        if noisy:
            def u(width: float, shape: tuple) -> torch.Tensor:
                return torch.from_numpy(self.rng.uniform(-width, width, shape))

            T = torch.from_numpy
            state = RobotState(0.0, T(pos), T(quat), T(v), T(w), T(q), T(qd), ee, sim.ee_quat, sim.docked)
            ns = add_noise(state, self.cfg.noise, u)
            ee = ee + (ns.base_pos.numpy() - pos)[:, None]
            pos, quat = ns.base_pos.numpy(), ns.base_quat.numpy()
            v, w, q, qd = ns.base_lin_vel.numpy(), ns.base_ang_vel.numpy(), ns.joint_pos.numpy(), ns.joint_vel.numpy()
        return ObsState(pos, quat_to_matrix(quat), v, w, q, qd, ee, normal, sim.docked)

    def _observe(self) -> TensorDict:
        target, previews = self._targets_ahead()
        self._target_next = target
        ff = (thrust_feedforward(target, self.desc.total_mass) if self.cfg.thrust_feedforward
              else np.zeros((self.n, 3)))
        if self.cfg.reference_feedback:
            ff = thrust_reference(target, ff, self._measure(False), self.cfg.thrust_kp, self.cfg.thrust_kd)
        self._thrust_ff = ff
        args = (target, previews, self.q_ref, self.q_nominal, self.prev_action, self.surface, self._thrust_ff)
        actor = build_obs(self._measure(True), *args)
        clean = build_obs(self._measure(False), *args)
        return obs_groups(actor, clean, self.mass_scale, self.sim.dock_force_norm())

    def get_observations(self) -> TensorDict:
        return self._obs

    @property
    def obs_size(self) -> int:
        return obs_size(self.zeta, self.n_dof, len(self.cfg.preview_s))

    # ------------------------------------------------------------------ step
    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        sim, cfg = self.sim, self.cfg
        a = np.clip(actions.detach().cpu().numpy().astype(float), -ACTION_CLIP, ACTION_CLIP)
        target = self._target_next
        prev_target = self.joint_target.copy()
        lo, hi = self.kin.lower, self.kin.upper
        self.joint_target = np.clip(self.q_ref + cfg.joint_action_scale * a[:, : self.n_dof],
                                    np.tile(lo, self.zeta), np.tile(hi, self.zeta))
        thrust = self._thrust_ff + cfg.thrust_action_scale * a[:, self.n_dof:]
        dock = self.dock_gate.numpy(self.t + self.dt, target.contact, sim.ee_pos, target.ee_pos, sim.docked)
        ev = sim.step(self.joint_target, thrust, dock)
        self.t += self.dt
        self.episode_length_buf += 1

        # Tracking errors against the targets this step aimed for.
        st, ev_t = sim.tensors(), sim.events_tensors
        tr = tracking(st, target, self.surface)
        reward, terms = self.acc.reward(st, tr, ev_t, self.joint_target, prev_target, thrust, a)
        reward = reward.numpy()
        self.prev_action = a

        terminated = ev.body_collision.copy()
        time_out = self.episode_length_buf.numpy() >= self.max_episode_length
        done = terminated | time_out
        log = StepAccounting.log(st, tr, terms, ev_t, torch.from_numpy(terminated))
        log["/curriculum/body_range"] = self.curriculum.body_range
        extras: dict = {"time_outs": torch.from_numpy(time_out & ~terminated), "log": log}
        ids = np.nonzero(done)[0]
        if len(ids):
            # steps actually simulated (episode_length_buf starts desynchronized)
            steps = np.maximum(self.acc.steps[ids].numpy(), 1)
            extras["episode"] = self.acc.episode(ids)
            mean_body = extras["episode"]["body_err"]
            # Only full-length episodes judge the curriculum (crashes and the desynchronized first
            # episodes end early, with errors that have had no time to grow).
            # Only episodes run at the current range count: an episode lasts 15 s, so without this
            # the range would keep growing on evidence gathered at the smaller ranges before it.
            full = (steps >= self.max_episode_length) & ~terminated[ids]
            full &= np.isclose(self.ep_range[ids], self.curriculum.body_range)
            self.curriculum.observe(mean_body[full])
            self._reset_envs(ids)
        target_next, _ = self._targets_ahead()
        self._update_reference(target_next, cfg.ik_iters)
        self._obs = self._observe()
        return (self._obs, torch.from_numpy(reward.astype(np.float32)), torch.from_numpy(done), extras)

