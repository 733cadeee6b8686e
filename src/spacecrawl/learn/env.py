"""The RL training environment (rsl_rl VecEnv contract), one for every target source and action mode.

Targets: a bank of plans, from either source of the config's `targets`:
  - "plans": windows of planner trajectories (learn/plan_library.py), as deployed;
  - "crawl": synthetic closed-form crawls (learn/crawl_library.py), one episode long each, with the
    §5.1.2 curriculum: an episode draws only plans whose body range the curriculum has reached.
Actions: with `residual = true` the action is added to a base controller, the impedance controller
on previewed targets (learn/residual.py, control/lead.py), one batched controller for all N robots,
each at its own plan, clock and docks; with `residual = false` it is the paper's direct action
about the nominal stance. What the policy learns on is what `spacecrawl track --controller rl` (or
`rl-paper`) runs. The physics may be a cheaper training model (`[sim]`, sim/engine.py SimModel).

Contract (rsl_rl 5.5.1 `VecEnv`):
- `get_observations() -> TensorDict` with groups "policy" (noisy in randomized episodes, what the
  robot measures; size `observations.obs_size`) and "critic" (noise-free policy observation plus
  privileged state: mass scale and dock hold forces).
- `step(actions (N, num_actions))` (27; 33 with the body action) -> (obs, rewards (N,), dones (N,), extras) with `extras["time_outs"]`
  (N,) for bootstrapping at the episode limit and `extras["log"]` (name -> value) holding the mean
  of every reward term as "/reward/<name>" and the tracking errors; `extras["episode"]` holds the
  finished episodes' means (errors, return) for the progress line and the curriculum.
- Environments that end are reset inside `step`; the returned observation is the new episode's.

Resets are batched: the unperturbed start pose of every plan sample is solved once (one batched
IK), so a nominal episode start is a lookup; perturbed starts are placed together.

Episodes: a window of `episode_s` (15 s) starting at a random plan sample (a crawl: at its start),
clipped at the plan's end, which is a time-out, bootstrapped; from the plan's pose at that sample
with the docks the plan has in contact there. With `window_lead_s` a window may begin before the
plan's start: it starts there, shorter, so that each plan time lies in as many windows. A share `randomize_share` of episodes draws the
Appendix A.3 perturbation (initial body offset, joint offsets, mass, observation noise) with the
same code as `track --randomize` (control/randomize.py); the rest run clean, as the nominal
evaluation does. Planner windows need no curriculum: every target is one the planner produced, so
there is no target range to grow (documented choice).

Rewards: named terms and weights of the config (learn/rewards.py); a body collision terminates
the episode.

Where it runs: every step-path quantity (the simulator state, the plan targets, the dock gate, the
noise, the observation, the rewards) is a torch tensor on the simulator's device, so on the warp
backend with a CUDA device the step stays on the GPU. Two things cross to the host: the residual's
impedance base (its model terms are MuJoCo C calls: `residual = true` is a CPU formulation; the
direct one is not) and the resets, which draw starts on the host from tables solved once (the clean
start of every plan sample, and a pool of randomized starts) and write them back in one batch.
"""

from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np
import torch
from tensordict import TensorDict

from spacecrawl.control.initial_pose import initial_poses
from spacecrawl.control.interface import Command, RobotState
from spacecrawl.errors import SpacecrawlError
from spacecrawl.control import randomize as rnd
from spacecrawl.plan.track import TrackPlan
from spacecrawl.learn.config import EnvConfig
from spacecrawl.learn.curriculum import BodyRangeCurriculum
from spacecrawl.learn.observations import obs_groups, obs_size
from spacecrawl.plan.bank import PlanBank
from spacecrawl.learn.residual import (ACTION_CLIP, body_map, make_base, ResidualSpec, compose, joint_vectors,
                                       obs_state, observation, observation_targets)
from spacecrawl.learn.step_accounting import StepAccounting, tracking
from spacecrawl.robot.kinematics import ArmKinematics
from spacecrawl.sim.engine import BatchSim, SimModel, SimTensors

# randomized starts solved once per run (one batched IK) and drawn from at every reset: an episode
# start costs a lookup, on any device; the pool is larger than any batch of envs resetting together
START_POOL = 4096


class TrackingEnv:
    """N robots, each tracking a plan of the bank (see the module docstring)."""

    def __init__(self, cfg: EnvConfig, n_envs: int, plans: list[TrackPlan], n_threads: int = 1, seed: int = 0,
                 device: str = "cpu", sim_model: SimModel | None = None, backend: str = "mujoco",
                 sim_device: str = "cpu", levels: np.ndarray | None = None):
        """levels (P,): each plan's body range for the curriculum (synthetic crawls, which
        episodes then track from their first sample); None: plan windows, no curriculum."""
        if not plans:
            raise SpacecrawlError("training on plans needs at least one plan")
        if levels is not None and len(levels) != len(plans):
            raise SpacecrawlError(f"{len(levels)} curriculum levels for {len(plans)} plans")
        self.cfg, self.device, self.plans = cfg, device, plans
        self.desc, surface = plans[0].robot, plans[0].surface
        self.sim = BatchSim(self.desc, surface, n_envs=n_envs, n_threads=n_threads, model=sim_model, backend=backend,
                            device=sim_device)
        sim = self.sim
        self.dev, self.dtype = sim.device, sim.dtype  # where the step runs
        self.surface = sim.surface
        self.num_envs = self.n = n_envs
        self.zeta, self.n_dof = sim.zeta, sim.n_arm_dof
        self.dt = sim.dt
        self.max_episode_length = int(round(cfg.episode_s / self.dt))
        self.rng = np.random.default_rng(seed)
        self.gen = torch.Generator(device=self.dev)  # the observation noise, drawn on the device
        self.gen.manual_seed(seed)
        self.bank = PlanBank(plans)
        self.tbank = self.bank.on(self.dev, self.dtype)
        self.kin = ArmKinematics(sim.model, self.desc)
        self.spec = ResidualSpec(cfg.joint_action_scale, cfg.thrust_action_scale,
                                 tuple(int(round(p / self.dt)) for p in cfg.preview_s), tuple(cfg.body_action_scale))
        self.num_actions = self.desc.action_size + self.spec.body_actions
        self.q_nominal, self.lower, self.upper = joint_vectors(self.desc)
        T = self._t
        self.q_nominal_t, self.lower_t, self.upper_t = T(self.q_nominal), T(self.lower), T(self.upper)
        rz = cfg.randomization

        N = n_envs
        # one base controller for all N robots, each on its own plan, clock and docks
        self.ctrl = make_base("impedance" if cfg.residual else "nominal", cfg.base)
        self.ctrl.reset(sim, self.bank)
        li = lambda: torch.zeros(N, dtype=torch.long, device=self.dev)  # noqa: E731
        self.noisy = torch.zeros(N, dtype=torch.bool, device=self.dev)  # envs whose episode is randomized: noisy observations
        self.plan_id, self.k0, self.k, self.k_end = li(), li(), li(), li()  # plan, window start, sample in it, last sample
        self.episode_length_buf = li()
        self.prev_action = torch.zeros((N, self.num_actions), dtype=self.dtype, device=self.dev)
        self.prev_joint_target = torch.zeros((N, self.n_dof), dtype=self.dtype, device=self.dev)
        self.acc = StepAccounting(N, self.n_dof, cfg.reward_weights, cfg.epsilon, self.dt, cfg.reward_clip,
                                  self.dev, self.dtype)
        self.levels = None if levels is None else np.asarray(levels, float)
        self.curriculum = (None if levels is None
                           else BodyRangeCurriculum(cfg.curriculum, float(self.levels.max())))
        self.ep_range = np.zeros(N)  # the curriculum's range each episode started at
        self.reset_seconds = 0.0  # wall time spent in episode resets (benchmarks/train_throughput.py)
        self._clean = self._clean_starts()
        self._pool = self._start_pool(START_POOL) if cfg.randomize_share > 0 else None
        if rz.mass_per_world:  # one mass per world for the whole run (the randomized share of worlds)
            rand = self.rng.uniform(size=N) < cfg.randomize_share
            self._set_mass(np.arange(N), np.where(rand, 1.0 + self.rng.uniform(-rz.mass, rz.mass, N), 1.0))
        self.expert = None  # attach_expert: a controller whose commands label the states (learn/imitation.py)
        self.expert_action = None
        self._reset_envs(np.arange(N))
        # Desynchronize the first episodes (cut them at random lengths; a time-out is bootstrapped):
        # otherwise all envs stay in phase, and every rollout shows PPO one phase of an episode
        # (e.g. only the recovery from randomized starts), a bias that the synchronized runs' curves
        # show as a 15 s oscillation of the errors.
        cut = torch.as_tensor(self.rng.integers(1, self.max_episode_length + 1, N), device=self.dev)
        self.k_end = torch.minimum(self.k_end, cut)
        self._obs = self._observe()

    def _t(self, x, dtype: torch.dtype | None = None) -> torch.Tensor:
        return torch.as_tensor(x, device=self.dev).to(dtype or self.dtype)

    # ------------------------------------------------------------------ reset
    def _place(self, p: np.ndarray, k0: np.ndarray, perts: list | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Start poses at samples k0 of plans p (batched IK): qpos, docks, whether the docked arms
        reach their anchors; perts: the perturbations (None: the clean starts)."""
        n = len(p)
        g = {key: self.bank.gather(key, p, k0) for key in ("base_pos", "base_euler", "ee_pos", "contact")}
        base = np.zeros((n, 3)) if perts is None else np.array([x.base_offset for x in perts])
        joints = np.zeros((n, self.n_dof)) if perts is None else np.array([x.joint_offset for x in perts])
        q, d, ok, _ = initial_poses(self.kin, self.sim.q_nominal, self.sim.arm_qadr, self.surface, g["base_pos"],
                                    g["base_euler"], g["ee_pos"], g["contact"], base, joints)
        return q, d, ok

    def _clean_starts(self, chunk: int = 4096) -> dict[str, np.ndarray]:
        """The unperturbed start pose at every sample of every plan where an episode may start
        (a crawl's first), solved once (batched IK), so that a nominal episode start costs a lookup: (P, K_max, nq) qpos, (P, K_max, zeta) docks,
        (P, K_max) whether the docked arms reach their anchors there."""
        P, K = len(self.plans), int(self.bank.lengths.max())
        pid, k = np.divmod(np.arange(P * K), K)
        valid = k < self.bank.lengths[pid] - 1
        if self.curriculum is not None:  # crawls are tracked from their first sample only
            valid &= k == 0
        out = {"qpos": np.zeros((P * K, self.sim.model.nq)), "docked": np.zeros((P * K, self.zeta), bool),
               "ok": np.zeros(P * K, bool)}
        idx = np.nonzero(valid)[0]
        for s in range(0, len(idx), chunk):
            sel = idx[s:s + chunk]
            out["qpos"][sel], out["docked"][sel], out["ok"][sel] = self._place(pid[sel], k[sel], None)
        return {key: v.reshape((P, K) + v.shape[1:]) for key, v in out.items()}

    def _eligible(self) -> np.ndarray:
        """The plans an episode may draw now: all, or those within the curriculum's range."""
        if self.curriculum is None:
            return np.arange(len(self.plans))
        return np.nonzero(self.levels <= self.curriculum.body_range + 1e-9)[0]

    def _draw_clean(self, n: int, plans: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """n windows whose clean start is placeable: (plan, start sample, samples cut off the window's
        length). A plan uniformly (among `plans`, default the eligible ones); a start uniformly in
        [-lead, plan end], where lead is `window_lead_s` in samples, and one before the plan's start
        begins at its start, shorter by as much, so that every plan time lies in as many windows
        (the plan's start, as `track` runs it, included); or a crawl's first. Redrawn where the
        docked arms cannot reach their anchors."""
        plans = self._eligible() if plans is None else plans
        p, k0, cut = np.zeros(n, int), np.zeros(n, int), np.zeros(n, int)
        lead = min(int(round(self.cfg.window_lead_s / self.dt)), self.max_episode_length - 1)
        todo = np.arange(n)
        for _ in range(20):
            p[todo] = plans[self.rng.integers(len(plans), size=len(todo))]
            if self.curriculum is None:
                span = np.maximum(1, self.bank.lengths[p[todo]] - 2) + lead
                v = (self.rng.uniform(size=len(todo)) * span).astype(int) - lead
                k0[todo], cut[todo] = np.maximum(v, 0), np.maximum(-v, 0)
            todo = todo[~self._clean["ok"][p[todo], k0[todo]]]
            if not len(todo):
                return p, k0, cut
        raise SpacecrawlError("could not place a robot at any plan window start")

    def _start_pool(self, size: int) -> dict[str, np.ndarray]:
        """`size` randomized starts (the A.3 draws of the config's randomization), placed together once."""
        out: dict[str, list] = {"p": [], "k0": [], "cut": [], "qpos": [], "docked": [], "mass_scale": []}
        have = 0
        for _ in range(20):  # a randomized start can be out of reach of a docked stance: draw more
            n = size - have
            p, k0, cut = self._draw_clean(n, np.arange(len(self.plans)))  # every plan: the curriculum filters at reset
            perts = [rnd.draw(self.rng, self.n_dof, self.cfg.randomization, self.q_nominal) for _ in range(n)]
            q, d, ok = self._place(p, k0, perts)
            for key, v in (("p", p), ("k0", k0), ("cut", cut), ("qpos", q), ("docked", d),
                           ("mass_scale", np.array([x.mass_scale for x in perts]))):
                out[key].append(v[ok])
            have += int(ok.sum())
            if have >= size:
                break
        if have == 0:
            raise SpacecrawlError("could not place a randomized robot at any plan window start")
        return {key: np.concatenate(v) for key, v in out.items()}

    def _reset_envs(self, ids) -> None:
        """New episodes for envs `ids`: a share `randomize_share` from the randomized pool, the rest
        clean starts, all written to the simulator in one batch."""
        t0 = time.perf_counter()
        sim = self.sim
        ids = np.asarray(ids.cpu() if torch.is_tensor(ids) else ids, int)
        n = len(ids)
        p, k0, cut = self._draw_clean(n)
        qpos, docked = self._clean["qpos"][p, k0], self._clean["docked"][p, k0]
        mass = np.ones(n)
        rand = (self.rng.uniform(size=n) < self.cfg.randomize_share) if self._pool is not None else np.zeros(n, bool)
        if rand.any():
            pool = self._pool
            usable = (np.arange(len(pool["p"])) if self.curriculum is None
                      else np.nonzero(np.isin(pool["p"], self._eligible()))[0])
            rand &= len(usable) > 0
        if rand.any():
            j = usable[self.rng.integers(len(usable), size=int(rand.sum()))]
            p[rand], k0[rand], cut[rand], qpos[rand], docked[rand], mass[rand] = (
                pool["p"][j], pool["k0"][j], pool["cut"][j], pool["qpos"][j], pool["docked"][j], pool["mass_scale"][j])
        ids_t = torch.as_tensor(ids, device=self.dev)
        self.noisy[ids_t] = self._t(rand, torch.bool)
        if not self.cfg.randomization.mass_per_world:
            self._set_mass(ids, mass)
        sim.reset(ids_t, qpos=qpos, docked=docked)
        self.plan_id[ids_t], self.k0[ids_t] = self._t(p, torch.long), self._t(k0, torch.long)
        self.k[ids_t] = 0
        self.k_end[ids_t] = torch.minimum(self.tbank.lengths[self.plan_id[ids_t]] - self.k0[ids_t] - 1,
                                          self.max_episode_length - self._t(cut, torch.long))
        self.acc.reset(ids_t)
        if self.curriculum is not None:
            self.ep_range[ids] = self.curriculum.body_range
        joints = sim.tensors().joint_pos[ids_t]
        self.ctrl.reset_envs(ids, joints.cpu().numpy())
        if self.expert is not None:
            self.expert.reset_envs(ids, joints.cpu().numpy())
        self.episode_length_buf[ids_t] = 0
        self.prev_action[ids_t] = 0.0
        self.prev_joint_target[ids_t] = joints
        self.reset_seconds += time.perf_counter() - t0

    @property
    def full(self) -> np.ndarray:
        """(N,) episodes that may run their whole length: they judge the curriculum when they end."""
        return (self.k_end >= self.max_episode_length).cpu().numpy()

    def _judge(self, ids: torch.Tensor, terminated: torch.Tensor, body_err: np.ndarray) -> None:
        """Feed the curriculum the mean body errors of the episodes that ran their whole length at
        the current range (crashes and the desynchronized first episodes end early, with errors
        that have had no time to grow; an episode started at a smaller range is old evidence)."""
        i = ids.cpu().numpy()
        full = self.full[i] & ~terminated[ids].cpu().numpy() & np.isclose(self.ep_range[i], self.curriculum.body_range)
        self.curriculum.observe(body_err[full])

    def _set_mass(self, ids: np.ndarray, mass: np.ndarray) -> None:
        """System mass scale `mass` for worlds `ids` (sim/engine.py `scale_mass`, as the harness does)."""
        self.sim.scale_mass(mass, ids)

    @property
    def mass_scale(self) -> torch.Tensor:
        """(N,) each world's body mass factor: the critic's privileged mass observation."""
        return self.sim.body_mass_scale

    # ------------------------------------------------------------------ observation
    def _states(self, st: SimTensors) -> tuple[RobotState, RobotState]:
        """The measured state and what the policy observes of it (noisy in randomized envs)."""
        s = RobotState(0.0, st.base_pos, st.base_quat, st.base_lin_vel, st.base_ang_vel, st.joint_pos, st.joint_vel,
                       st.ee_pos, st.ee_quat, st.docked)
        if self.cfg.randomize_share <= 0:
            return s, s
        gen = self.gen

        def u(width: float, shape: tuple) -> torch.Tensor:
            return (2 * torch.rand(shape, generator=gen, device=self.dev, dtype=self.dtype) - 1) * width

        ns = rnd.add_noise(s, self.cfg.randomization.noise, u)
        m = self.noisy[:, None]
        w = lambda a, b: torch.where(m, a, b)  # noqa: E731
        return s, RobotState(0.0, w(ns.base_pos, s.base_pos), w(ns.base_quat, s.base_quat),
                             w(ns.base_lin_vel, s.base_lin_vel), w(ns.base_ang_vel, s.base_ang_vel),
                             w(ns.joint_pos, s.joint_pos), w(ns.joint_vel, s.joint_vel), s.ee_pos, s.ee_quat, s.docked)

    def attach_expert(self, options) -> None:
        """Label every observed state with the command of the impedance controller on previewed
        targets (control/lead.py `options`), as an action of this env (`expert_action`, (N, A)):
        the demonstrations of learn/imitation.py. Its docks and feed-forward torques are not part of
        the action; the env's own base keeps the docks."""
        if self.cfg.residual or self.spec.body_actions:
            raise SpacecrawlError("an expert labels direct actions only (env.residual = false, no body action)")
        self.expert = make_base("impedance", options)
        self.expert.reset(self.sim, self.bank)
        self.expert.reset_envs(np.arange(self.n), self.sim.tensors().joint_pos.cpu().numpy())
        self._obs = self._observe()

    def _base(self, noisy: RobotState, k_plan: torch.Tensor) -> Command:
        """The base controller's command (from the noisy state, as deployed), as tensors."""
        if not self.cfg.residual:  # the nominal stance and the dock gate: on the device
            return self.ctrl.act(noisy, self._gait_targets(k_plan))
        return self._host_command(self.ctrl, noisy, k_plan)

    def _host_command(self, ctrl, noisy: RobotState, k_plan: torch.Tensor) -> Command:
        """The impedance controller's command: NumPy on the host (its model terms are MuJoCo C calls)."""
        f = lambda x: x.detach().cpu().numpy().astype(float) if x.dtype.is_floating_point else x.cpu().numpy()  # noqa: E731
        host = RobotState(0.0, *(f(getattr(noisy, k)) for k in ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel",
                                                                "joint_pos", "joint_vel", "ee_pos", "ee_quat", "docked")))
        targets = self.bank.targets(self.plan_id.cpu().numpy(), k_plan.cpu().numpy())
        host.t = targets.t
        cmd = ctrl.act(host, targets)
        T = self._t
        return Command(joint_targets=T(cmd.joint_targets), thrust=T(cmd.thrust), dock=T(cmd.dock, torch.bool),
                       joint_torque=None if cmd.joint_torque is None else T(cmd.joint_torque))

    def _gait_targets(self, k_plan: torch.Tensor) -> SimpleNamespace:
        """What the nominal base reads of the plan at sample k_plan: the clock, the gait and the EE targets."""
        g = self.tbank.gather
        return SimpleNamespace(t=self.tbank.t0[self.plan_id] + k_plan.to(self.dtype) * self.tbank.dt,
                               contact=g("contact", self.plan_id, k_plan), ee_pos=g("ee_pos", self.plan_id, k_plan))

    def _observe(self, st: SimTensors | None = None) -> TensorDict:
        """Baseline commands for every env and the observations, from the state `st` (read here if
        not given: after resets)."""
        st = self.sim.tensors() if st is None else st
        state, noisy = self._states(st)
        k_plan = self.k0 + self.k
        self._base_cmd = self._base(noisy, k_plan)
        if self.expert is not None:  # its command as a direct action (the inverse of `compose`)
            ex = self._host_command(self.expert, noisy, k_plan)
            a = torch.cat([(ex.joint_targets - self.q_nominal_t) / self.spec.joint_action_scale,
                           ex.thrust / self.spec.thrust_action_scale], -1)
            self.expert_action = torch.clamp(a, -ACTION_CLIP, ACTION_CLIP)
        self._body_map = body_map(self.kin, self._base_cmd.joint_targets, st.docked) if self.spec.body_actions else None
        args = (self.tbank, self.plan_id, k_plan, self.spec, self._base_cmd, self.q_nominal_t, self.prev_action,
                self.surface, observation_targets(self.tbank, self.plan_id, k_plan, self.spec))  # sampled once for both
        actor = observation(obs_state(noisy), *args)
        clean = observation(obs_state(state), *args)
        return obs_groups(actor, clean, self.mass_scale, st.dock_force_norm)

    def get_observations(self) -> TensorDict:
        return self._obs

    @property
    def obs_size(self) -> int:
        return obs_size(self.zeta, self.n_dof, len(self.cfg.preview_s), self.spec.body_actions)

    # ------------------------------------------------------------------ step
    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        sim = self.sim
        a = torch.clamp(self._t(actions.detach()), -ACTION_CLIP, ACTION_CLIP)
        cmd = compose(self._base_cmd, a, self.spec, self.lower_t, self.upper_t, self._body_map)
        ev = sim.step_tensors(cmd.joint_targets, cmd.thrust, cmd.dock, cmd.joint_torque)
        self.k += 1
        self.episode_length_buf += 1
        target = self.tbank.sample(self.plan_id, self.k0 + self.k)

        st = sim.tensors()
        tr = tracking(st, target, self.surface)
        reward, terms = self.acc.reward(st, tr, ev, cmd.joint_targets, self.prev_joint_target, cmd.thrust, a)
        self.prev_joint_target = cmd.joint_targets
        self.prev_action = a

        terminated = ev.body_collision
        time_out = self.k >= self.k_end
        done = terminated | time_out
        log = StepAccounting.log(st, tr, terms, ev, terminated)
        if self.curriculum is not None:
            log["/curriculum/body_range"] = self.curriculum.body_range
        extras: dict = {"time_outs": time_out & ~terminated, "log": log}
        ids = torch.nonzero(done).flatten()  # the one wait for the device per step: which envs end
        if len(ids):
            extras["episode"] = self.acc.episode(ids)
            if self.curriculum is not None:
                self._judge(ids, terminated, extras["episode"]["body_err"])
            self._reset_envs(ids)
        self._obs = self._observe(None if len(ids) else st)  # the state read once, unless resets changed it
        return self._obs, reward.to(torch.float32), done, extras
