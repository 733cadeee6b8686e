"""The RL environment on planner trajectories (rsl_rl VecEnv contract, as learn/env.py).

Each environment tracks a window of one plan from the plan library (learn/plan_library.py),
driven by the policy's action added to a base (learn/residual.py): with `residual = true` the
impedance controller on previewed targets (control/lead.py), one batched controller for all N
robots, each at its own plan, clock and docks; with `residual = false` the nominal stance (the
paper's direct actions). What the policy learns on is what `spacecrawl track --controller rl`
(or `rl-paper`) runs. The physics may be a cheaper training model (`[sim]`, sim/engine.py SimModel).

Resets are batched: the unperturbed start pose of every plan sample is solved once (one batched
IK), so a nominal episode start is a lookup; perturbed starts are placed together.

Episodes: a window of `episode_s` (15 s) starting at a random plan sample (clipped at the plan's
end, which is a time-out, bootstrapped), from the plan's pose at that sample with the docks the
plan has in contact there. A share `randomize_share` of episodes draws the Appendix A.3
perturbation (initial body offset, joint offsets, mass, observation noise) with the same code as
`track --randomize` (control/randomize.py); the rest run clean, as the nominal evaluation does.
The §5.1.2 distance curriculum is replaced by the plan library's distribution: every target is
one the planner produced, so there is no target range to grow (documented choice).

Rewards: the same named terms and weights as learn/env.py (learn/rewards.py); a body collision
terminates the episode.
"""

from __future__ import annotations

import time

import numpy as np
import torch
from tensordict import TensorDict

from spacecrawl.control.initial_pose import initial_poses
from spacecrawl.control.interface import RobotState
from spacecrawl.errors import SpacecrawlError
from spacecrawl.control import randomize as rnd
from spacecrawl.control.track_plan import TrackPlan
from spacecrawl.learn.config import EnvConfig
from spacecrawl.learn.observations import obs_groups, obs_size
from spacecrawl.learn.residual import (ACTION_CLIP, make_base, PlanBank, ResidualSpec, compose, joint_vectors, obs_state,
                                       observation, observation_targets)
from spacecrawl.learn.step_accounting import StepAccounting, tracking
from spacecrawl.robot.kinematics import ArmKinematics
from spacecrawl.sim.engine import BatchSim, SimModel


class PlanTrackingEnv:
    """N robots, each tracking a plan window with the residual controller."""

    def __init__(self, cfg: EnvConfig, n_envs: int, plans: list[TrackPlan], n_threads: int = 1, seed: int = 0,
                 device: str = "cpu", sim_model: SimModel | None = None, backend: str = "mujoco",
                 sim_device: str = "cpu"):
        if not plans:
            raise SpacecrawlError("training on plans needs at least one plan")
        self.cfg, self.device, self.plans = cfg, device, plans
        self.desc, surface = plans[0].robot, plans[0].surface
        self.sim = BatchSim(self.desc, surface, n_envs=n_envs, n_threads=n_threads, model=sim_model, backend=backend,
                            device=sim_device)
        self.surface = self.sim.surface
        self.num_envs = self.n = n_envs
        self.zeta, self.n_dof = self.sim.zeta, self.sim.n_arm_dof
        self.num_actions = self.desc.action_size
        self.dt = self.sim.dt
        self.max_episode_length = int(round(cfg.episode_s / self.dt))
        self.rng = np.random.default_rng(seed)
        self.bank = PlanBank(plans)
        self.kin = ArmKinematics(self.sim.model, self.desc)
        self.spec = ResidualSpec(cfg.joint_action_scale, cfg.thrust_action_scale,
                                 tuple(int(round(p / self.dt)) for p in cfg.preview_s))
        self.q_nominal, self.lower, self.upper = joint_vectors(self.desc)
        rz = cfg.randomization
        self.rand_spec = rz.spec(cfg.noise)
        self._qfrc_act = self.sim.batch.bind("qfrc_actuator")
        self._mass = self.sim.batch.expand("body_mass")
        self._mass0 = self._mass[0].copy()
        self._inertia = self.sim.batch.expand("body_inertia")
        self._inertia0 = self._inertia[0].copy()

        N = n_envs
        # one base controller for all N robots, each on its own plan, clock and docks
        self.ctrl = make_base("impedance" if cfg.residual else "nominal", cfg.base)
        self.ctrl.reset(self.sim, self.bank)
        self.pert: list[rnd.RunPerturbation | None] = [None] * N
        self.noisy = np.zeros(N, bool)  # envs whose episode is randomized: their observations are noisy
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
        self.reset_seconds = 0.0  # wall time spent in episode resets (benchmarks/train_throughput.py)
        self._clean = self._clean_starts()
        self._reset_envs(np.arange(N))
        # Desynchronize the first episodes (cut them at random lengths; a time-out is bootstrapped):
        # otherwise all envs stay in phase, and every rollout shows PPO one phase of an episode
        # (e.g. only the recovery from randomized starts), a bias that the synchronized runs' curves
        # show as a 15 s oscillation of the errors.
        cut = self.rng.integers(1, self.max_episode_length + 1, N)
        self.k_end = np.minimum(self.k_end, cut)
        self._obs = self._observe()

    # ------------------------------------------------------------------ reset
    def _draw_starts(self, n: int) -> tuple[np.ndarray, np.ndarray, list]:
        """n episode starts: a plan, a start sample in it, and a perturbation (randomize_share of them)."""
        p = self.rng.integers(len(self.plans), size=n)
        k0 = (self.rng.uniform(size=n) * np.maximum(1, self.bank.lengths[p] - 2)).astype(int)
        randomized = self.rng.uniform(size=n) < self.cfg.randomize_share
        perts = [rnd.draw(self.rng, self.n_dof, self.rand_spec if r else None, self.q_nominal) for r in randomized]
        return p, k0, perts

    def _clean_starts(self, chunk: int = 4096) -> dict[str, np.ndarray]:
        """The unperturbed start pose at every sample of every plan, solved once (batched IK), so
        that a nominal episode start costs a lookup: (P, K_max, nq) qpos, (P, K_max, zeta) docks,
        (P, K_max) whether the docked arms reach their anchors there."""
        P, K = len(self.plans), int(self.bank.lengths.max())
        pid, k = np.divmod(np.arange(P * K), K)
        valid = k < self.bank.lengths[pid] - 1
        out = {"qpos": np.zeros((P * K, self.sim.model.nq)), "docked": np.zeros((P * K, self.zeta), bool),
               "ok": np.zeros(P * K, bool)}
        idx = np.nonzero(valid)[0]
        for s in range(0, len(idx), chunk):
            sel = idx[s:s + chunk]
            g = {key: self.bank.gather(key, pid[sel], k[sel]) for key in ("base_pos", "base_euler", "ee_pos", "contact")}
            q, d, ok, _ = initial_poses(self.kin, self.sim.q_nominal, self.sim.arm_qadr, self.surface, g["base_pos"],
                                        g["base_euler"], g["ee_pos"], g["contact"], np.zeros((len(sel), 3)),
                                        np.zeros((len(sel), self.n_dof)))
            out["qpos"][sel], out["docked"][sel], out["ok"][sel] = q, d, ok
        return {key: v.reshape((P, K) + v.shape[1:]) for key, v in out.items()}

    def _reset_envs(self, ids: np.ndarray) -> None:
        """New episodes for envs `ids`: placed in their plans' poses together (one batched IK)."""
        t0 = time.perf_counter()
        sim, bank, ids = self.sim, self.bank, np.asarray(ids, int)
        qpos = np.zeros((len(ids), sim.model.nq))
        docked = np.zeros((len(ids), self.zeta), bool)
        pending = np.ones(len(ids), bool)
        for _ in range(20):  # a randomized start can be out of reach of a docked stance: redraw
            todo = np.nonzero(pending)[0]
            p, k0, perts = self._draw_starts(len(todo))
            q, d, ok = self._clean["qpos"][p, k0], self._clean["docked"][p, k0], self._clean["ok"][p, k0].copy()
            rand = np.array([x.spec is not None for x in perts])
            if rand.any():  # perturbed starts: placed here, together
                r = np.nonzero(rand)[0]
                g = {key: bank.gather(key, p[r], k0[r]) for key in ("base_pos", "base_euler", "ee_pos", "contact")}
                q[r], d[r], ok[r], _ = initial_poses(self.kin, sim.q_nominal, sim.arm_qadr, self.surface, g["base_pos"],
                                                     g["base_euler"], g["ee_pos"], g["contact"],
                                                     np.array([perts[i].base_offset for i in r]),
                                                     np.array([perts[i].joint_offset for i in r]))
            for j in np.nonzero(ok)[0]:  # bookkeeping of the placed ones (a loop over resets, not steps)
                i = todo[j]
                qpos[i], docked[i], pending[i] = q[j], d[j], False
                e = ids[i]
                self.plan_id[e], self.k0[e], self.pert[e] = p[j], k0[j], perts[j]
            if not pending.any():
                break
        else:
            raise SpacecrawlError("could not place a robot at any plan window start")
        b = sim.body_id
        # the system mass change goes to the body (the fuel), as control/randomize.py does
        scale = np.array([self.pert[e].mass_scale for e in ids])
        self.noisy[ids] = [self.pert[e].spec is not None for e in ids]
        self.mass_scale[ids] = 1.0 + (scale - 1.0) * self.desc.total_mass / self._mass0[b]
        self._mass[ids, b] = self._mass0[b] * self.mass_scale[ids]
        self._inertia[ids, b] = self._inertia0[b] * self.mass_scale[ids, None]
        sim.batch.set_const(ids)
        sim.reset(ids, qpos=qpos, docked=docked)
        self.k[ids] = 0
        self.k_end[ids] = np.minimum(bank.lengths[self.plan_id[ids]] - self.k0[ids] - 1, self.max_episode_length)
        self.acc.reset(ids)
        self.ctrl.reset_envs(ids, sim.joint_pos[ids])
        self.episode_length_buf[ids] = 0
        self.prev_action[ids] = 0.0
        self.prev_joint_target[ids] = sim.joint_pos[ids]
        self.reset_seconds += time.perf_counter() - t0

    # ------------------------------------------------------------------ observation
    def _states(self) -> tuple[RobotState, RobotState]:
        """The measured state and what the policy observes of it (noisy in randomized envs), read once."""
        s = RobotState.from_sim(self.sim, 0.0)
        noisy_ids = self.noisy
        if not noisy_ids.any():
            return s, s
        ns = rnd.RunPerturbation(np.zeros(3), np.zeros(self.n_dof), 1.0, self.rand_spec).observe(s, self.rng)
        m = noisy_ids[:, None]
        return s, RobotState(0.0, np.where(m, ns.base_pos, s.base_pos), np.where(m, ns.base_quat, s.base_quat),
                             np.where(m, ns.base_lin_vel, s.base_lin_vel), np.where(m, ns.base_ang_vel, s.base_ang_vel),
                             np.where(m, ns.joint_pos, s.joint_pos), np.where(m, ns.joint_vel, s.joint_vel),
                             s.ee_pos, s.ee_quat, s.docked)

    def _observe(self) -> TensorDict:
        """Baseline commands for every env (from the noisy state, as deployed) and the observations."""
        state, noisy = self._states()
        k_plan = self.k0 + self.k
        targets = self.bank.targets(self.plan_id, k_plan)
        noisy.t = targets.t
        self._base = self.ctrl.act(noisy, targets)
        args = (self.bank, self.plan_id, k_plan, self.spec, self._base, self.q_nominal, self.prev_action,
                self.surface, observation_targets(self.bank, self.plan_id, k_plan, self.spec))  # sampled once for both
        actor = observation(obs_state(noisy), *args)
        clean = observation(obs_state(state), *args)
        return obs_groups(actor, clean, self.mass_scale, self.sim.dock_force_norm())

    def get_observations(self) -> TensorDict:
        return self._obs

    @property
    def obs_size(self) -> int:
        return obs_size(self.zeta, self.n_dof, len(self.cfg.preview_s))

    # ------------------------------------------------------------------ step
    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        sim = self.sim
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
        done = terminated | time_out
        log = StepAccounting.log(sim, tr, terms, ev, terminated)
        extras: dict = {"time_outs": torch.from_numpy(time_out & ~terminated), "log": log}
        ids = np.nonzero(done)[0]
        if len(ids):
            extras["episode"] = self.acc.episode(ids)
            self._reset_envs(ids)
        self._obs = self._observe()
        return (self._obs, torch.from_numpy(reward.astype(np.float32)), torch.from_numpy(done), extras)
