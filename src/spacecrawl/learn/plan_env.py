"""The RL environment on planner trajectories (rsl_rl VecEnv contract, as learn/env.py).

Each environment tracks a window of one plan from the plan library (learn/plan_library.py),
driven by the residual controller of learn/residual.py: its own base controller (impedance on
previewed targets, control/lead.py, n=1) plus the policy's action. So what the policy
learns on is exactly what `spacecrawl track --controller rl` runs.

Episodes: a window of `episode_s` (15 s) starting at a random plan sample (clipped at the plan's
end, which is a time-out, bootstrapped), from the plan's pose at that sample with the docks the
plan has in contact there. A share `randomize_share` of episodes draws the Appendix A.3
perturbation (initial body offset, joint offsets, mass, observation noise) with the same code as
`track --randomize` (evaluate/randomize.py); the rest run clean, as the nominal evaluation does.
The §5.1.2 distance curriculum is replaced by the plan library's distribution: every target is
one the planner produced, so there is no target range to grow (documented choice).

Rewards: the same named terms and weights as learn/env.py (learn/rewards.py); a body collision
terminates the episode.
"""

from __future__ import annotations

import numpy as np
import torch
from tensordict import TensorDict

from spacecrawl.control.lead import LeadImpedanceController
from spacecrawl.control.interface import RobotState
from spacecrawl.errors import SpacecrawlError
from spacecrawl.evaluate import randomize as rnd
from spacecrawl.control.track_plan import TrackPlan
from spacecrawl.evaluate.runner import initial_pose
from spacecrawl.learn.config import EnvConfig
from spacecrawl.learn.observations import obs_groups, obs_size
from spacecrawl.learn.residual import (ACTION_CLIP, PlanBank, ResidualSpec, compose, joint_vectors, obs_state,
                                       observation)
from spacecrawl.learn.step_accounting import StepAccounting, tracking
from spacecrawl.sim.engine import BatchSim


class _EnvView:
    """What a controller's reset reads of the simulator, for one environment of the batch."""

    def __init__(self, sim: BatchSim, e: int):
        self.desc, self.surface, self.model = sim.desc, sim.surface, sim.model
        self.n, self.zeta, self.nj, self.dt = 1, sim.zeta, sim.nj, sim.dt
        self.arm_qadr, self.arm_vadr, self.q_nominal = sim.arm_qadr, sim.arm_vadr, sim.q_nominal
        self.joint_pos = sim.joint_pos[e:e + 1].copy()
        self.docked = sim.docked[e:e + 1].copy()


class PlanTrackingEnv:
    """N robots, each tracking a plan window with the residual controller."""

    def __init__(self, cfg: EnvConfig, n_envs: int, plans: list[TrackPlan], n_threads: int = 1, seed: int = 0,
                 device: str = "cpu", paired: bool = False):
        if not plans:
            raise SpacecrawlError("training on plans needs at least one plan")
        if paired and n_envs % 2:
            raise SpacecrawlError(f"antithetic pairs need an even number of environments (got {n_envs})")
        # Twin pairs (envs 2i, 2i+1) for learn/antithetic.py: the same start, perturbation and sensor
        # noise, and episodes that end together, so that the twins differ only by their actions.
        self.paired = paired
        self.cfg, self.device, self.plans = cfg, device, plans
        self.desc, surface = plans[0].robot, plans[0].surface
        self.sim = BatchSim(self.desc, surface, n_envs=n_envs, n_threads=n_threads)
        self.surface = self.sim.surface
        self.num_envs = self.n = n_envs
        self.zeta, self.n_dof = self.sim.zeta, self.sim.n_arm_dof
        self.num_actions = self.desc.action_size
        self.dt = self.sim.dt
        self.max_episode_length = int(round(cfg.episode_s / self.dt))
        self.rng = np.random.default_rng(seed)
        self.bank = PlanBank(plans)
        self.spec = ResidualSpec(cfg.joint_action_scale, cfg.thrust_action_scale,
                                 tuple(int(round(p / self.dt)) for p in cfg.preview_s))
        self.q_nominal, self.lower, self.upper = joint_vectors(self.desc)
        rz = cfg.randomization
        self.rand_spec = rnd.Randomization(base_pos=float(max(rz.init_body_pos)), joint_pos=rz.init_joint,
                                           mass_frac=rz.mass, noise=cfg.noise)
        self._qfrc_act = self.sim.batch.bind("qfrc_actuator")
        self._mass = self.sim.batch.expand("body_mass")
        self._mass0 = self._mass[0].copy()
        self._inertia = self.sim.batch.expand("body_inertia")
        self._inertia0 = self._inertia[0].copy()

        N = n_envs
        # one base controller for all N robots, each on its own plan, clock and docks
        self.ctrl = LeadImpedanceController(cfg.base)
        self.ctrl.reset(self.sim, self.bank)
        self.window: list[TrackPlan | None] = [None] * N  # the plan window each env tracks (for inspection)
        self.pert: list[rnd.RunPerturbation | None] = [None] * N
        self.plan_id = np.zeros(N, int)
        self.k0 = np.zeros(N, int)  # window start in the plan
        self.k = np.zeros(N, int)  # current sample in the window
        self.k_end = np.zeros(N, int)  # last sample of the window
        self.mass_scale = np.ones(N)
        self.episode_length_buf = torch.zeros(N, dtype=torch.long)
        self.prev_action = np.zeros((N, self.num_actions))
        self.prev_joint_target = np.zeros((N, self.n_dof))
        self.acc = StepAccounting(N, self.n_dof, cfg.reward_weights, cfg.epsilon, self.dt, cfg.reward_clip)
        self.curriculum = None  # the plan library replaces the distance curriculum
        for e in range(0, N, self._group):
            self._reset_env(e)
        # Desynchronize the first episodes (cut them at random lengths; a time-out is bootstrapped):
        # otherwise all envs stay in phase, and every rollout shows PPO one phase of an episode
        # (e.g. only the recovery from randomized starts), a bias that the synchronized runs' curves
        # show as a 15 s oscillation of the errors.
        cut = self.rng.integers(1, self.max_episode_length + 1, N // self._group)
        self.k_end = np.minimum(self.k_end, np.repeat(cut, self._group))
        self._obs = self._observe()

    @property
    def _group(self) -> int:
        return 2 if self.paired else 1

    # ------------------------------------------------------------------ reset
    def _reset_env(self, e: int) -> None:
        """A new episode for env e (and its twin e + 1 when paired: e is then even)."""
        sim = self.sim
        for _ in range(20):  # a randomized start can be out of reach of a docked stance: redraw
            p = int(self.rng.integers(len(self.plans)))
            plan = self.plans[p]
            k0 = int(self.rng.integers(0, max(1, plan.n_samples - 2)))
            win = plan.window(k0)
            randomized = self.rng.uniform() < self.cfg.randomize_share
            pert = rnd.draw(self.rng, self.n_dof, self.rand_spec if randomized else None)
            try:
                qpos, docked = initial_pose(_EnvView(sim, e), win, pert)
                break
            except SpacecrawlError:
                continue
        else:
            raise SpacecrawlError("could not place a robot at any plan window start")
        ids = np.arange(e, e + self._group)
        b = sim.body_id
        # the system mass change goes to the body (the fuel), as evaluate/randomize.py does
        self.mass_scale[ids] = 1.0 + (pert.mass_scale - 1.0) * self.desc.total_mass / self._mass0[b]
        self._mass[ids, b] = self._mass0[b] * self.mass_scale[ids]
        self._inertia[ids, b] = self._inertia0[b] * self.mass_scale[ids, None]
        sim.batch.set_const(ids)
        sim.reset(ids, qpos=np.repeat(qpos[None], len(ids), 0), docked=np.repeat(docked[None], len(ids), 0))
        self.plan_id[ids], self.k0[ids], self.k[ids] = p, k0, 0
        self.k_end[ids] = min(win.n_samples - 1, self.max_episode_length)
        for i in ids:
            self.window[i], self.pert[i] = win, pert
            self.acc.reset(i)
        self.ctrl.reset_envs(ids, sim.joint_pos[ids])
        self.episode_length_buf[ids] = 0
        self.prev_action[ids] = 0.0
        self.prev_joint_target[ids] = sim.joint_pos[ids]

    # ------------------------------------------------------------------ observation
    def _state(self, noisy: bool) -> RobotState:
        s = RobotState.from_sim(self.sim, 0.0)
        if not noisy:
            return s
        noisy_ids = np.array([p.spec is not None for p in self.pert])
        if not noisy_ids.any():
            return s
        ns = rnd.RunPerturbation(np.zeros(3), np.zeros(self.n_dof), 1.0, self.rand_spec).observe(s, self.rng,
                                                                                                 self._group)
        m = noisy_ids[:, None]
        return RobotState(0.0, np.where(m, ns.base_pos, s.base_pos), np.where(m, ns.base_quat, s.base_quat),
                          np.where(m, ns.base_lin_vel, s.base_lin_vel), np.where(m, ns.base_ang_vel, s.base_ang_vel),
                          np.where(m, ns.joint_pos, s.joint_pos), np.where(m, ns.joint_vel, s.joint_vel),
                          s.ee_pos, s.ee_quat, s.docked)

    def _observe(self) -> TensorDict:
        """Baseline commands for every env (from the noisy state, as deployed) and the observations."""
        noisy = self._state(True)
        k_plan = self.k0 + self.k
        targets = self.bank.targets(self.plan_id, k_plan)
        noisy.t = targets.t
        self._base = self.ctrl.act(noisy, targets)
        args = (self.bank, self.plan_id, k_plan, self.spec, self._base, self.q_nominal, self.prev_action,
                self.surface)
        actor = observation(obs_state(noisy), *args)
        clean = observation(obs_state(self._state(False)), *args)
        return obs_groups(actor, clean, self.mass_scale, self.sim.dock_force_norm())

    def get_observations(self) -> TensorDict:
        return self._obs

    @property
    def obs_size(self) -> int:
        return obs_size(self.zeta, self.n_dof, len(self.cfg.preview_s))

    # ------------------------------------------------------------------ step
    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        sim, cfg = self.sim, self.cfg
        a = actions.detach().cpu().numpy().astype(float)
        cmd = compose(self._base, a, self.spec, self.lower, self.upper)
        ev = sim.step(cmd.joint_targets, cmd.thrust, cmd.dock, cmd.joint_torque)
        self.k += 1
        self.episode_length_buf += 1
        target = self.bank.sample(self.plan_id, self.k0 + self.k)

        tr = tracking(sim, target, self.surface)
        a = np.clip(a, -ACTION_CLIP, ACTION_CLIP)
        reward, terms = self.acc.reward(sim, tr, ev, self._qfrc_act[:, sim.arm_vadr], cmd.joint_targets,
                                        self.prev_joint_target, cmd.thrust, a)
        self.prev_joint_target = cmd.joint_targets
        self.prev_action = a

        terminated = ev.body_collision.copy()
        time_out = self.k >= self.k_end
        if self.paired:  # a pair ends together: the twin that did not end is cut (a bootstrapped time-out)
            ends = np.repeat((terminated | time_out).reshape(-1, 2).any(1), 2)
            time_out = ends & ~terminated
        done = terminated | time_out
        log = StepAccounting.log(sim, tr, terms, ev, terminated)
        extras: dict = {"time_outs": torch.from_numpy(time_out & ~terminated), "log": log}
        ids = np.nonzero(done)[0]
        if len(ids):
            extras["episode"] = self.acc.episode(ids)
            for e in ids[::self._group]:
                self._reset_env(int(e))
        self._obs = self._observe()
        return (self._obs, torch.from_numpy(reward.astype(np.float32)), torch.from_numpy(done), extras)
