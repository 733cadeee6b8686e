"""The RL environment on planner windows and the residual controller: a zero action is exactly the
impedance baseline (in training and in deployment), the VecEnv contract holds, windows start on
the plan, and a body collision ends the episode with its penalty."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("rsl_rl")

from synthetic_plans import crawl_plan  # noqa: E402

from spacecrawl.config import ConfigError  # noqa: E402
from spacecrawl.control.impedance import ImpedanceController  # noqa: E402
from spacecrawl.learn.controller import ResidualPolicyController, make_policy_controller  # noqa: E402
from spacecrawl.control.lead import LeadImpedanceController, LeadOptions  # noqa: E402
from spacecrawl.evaluate.controllers import make_controller  # noqa: E402
from spacecrawl.evaluate.runner import run_tracking  # noqa: E402
from spacecrawl.learn.config import load_train_config  # noqa: E402
from spacecrawl.learn.observations import obs_size  # noqa: E402
from spacecrawl.learn.policy_file import save_constant_policy  # noqa: E402
from spacecrawl.learn.env import TrackingEnv  # noqa: E402
from spacecrawl.learn.plan_library import draw_scenarios  # noqa: E402
from spacecrawl.plan.bank import PlanBank  # noqa: E402
from spacecrawl.robot import load_robot  # noqa: E402

N = 6


@pytest.fixture(scope="module")
def plans(two_crawls):
    return two_crawls


@pytest.fixture(scope="module")
def env(plans) -> TrackingEnv:
    cfg = replace(load_train_config("cpu").env, randomize_share=0.5)
    return TrackingEnv(cfg, N, plans, n_threads=1, seed=2)


def test_plan_bank_gathers_each_env_at_its_own_sample(plans):
    bank = PlanBank(plans)
    s = bank.sample(np.array([0, 1, 1]), np.array([3, 10, 10_000]))
    np.testing.assert_allclose(s.base_pos[0], plans[0].base_pos[3])
    np.testing.assert_allclose(s.ee_pos[1], plans[1].ee_pos[10])
    np.testing.assert_allclose(s.base_pos[2], plans[1].base_pos[-1])  # held after the end
    np.testing.assert_array_equal(s.contact[1], plans[1].contact[10])


@pytest.mark.slow
def test_shapes_and_no_nan_under_random_actions(env: TrackingEnv):
    obs = env.get_observations()
    size = obs_size(env.zeta, env.n_dof, len(env.cfg.preview_s), env.spec.body_actions)
    assert obs["policy"].shape == (N, size) and obs["critic"].shape == (N, size + 1 + env.zeta)
    rng = torch.Generator().manual_seed(0)
    for _ in range(250):  # 5 s: longer than either plan, so windows end and reset
        obs, rew, done, extras = env.step(torch.randn(N, env.num_actions, generator=rng))
        assert rew.shape == (N,) and done.shape == (N,) and extras["time_outs"].shape == (N,)
        assert torch.isfinite(obs["policy"]).all() and torch.isfinite(obs["critic"]).all()
        assert torch.isfinite(rew).all()
    assert "/reward/ee_pos" in extras["log"] and "/track/body_err" in extras["log"]


def test_windows_start_on_the_plan_and_end_with_it(env: TrackingEnv):
    env._reset_envs(np.arange(N))  # all together: one batched placement
    for e in range(N):
        plan, k0 = env.plans[int(env.plan_id[e])], int(env.k0[e])
        if not env.noisy[e]:  # clean starts sit on the plan's pose at the window start
            np.testing.assert_allclose(env.sim.base_pos[e], plan.base_pos[k0], atol=1e-9)
        np.testing.assert_array_equal(env.sim.docked[e], plan.contact[k0])
        full = min(plan.n_samples - k0 - 1, env.max_episode_length)
        if k0 > 0:
            assert env.k_end[e] == full
        else:  # a window drawn before the plan's start (window_lead_s) starts at it, shorter
            assert 1 <= env.k_end[e] <= full
    env.k[:] = env.k_end - 1
    _, _, done, extras = env.step(torch.zeros(N, env.num_actions))
    assert done.all() and extras["time_outs"].all() and (env.k == 0).all()


@pytest.mark.parametrize("lead_s", [0.0, 15.0])
def test_windows_cover_every_plan_time_alike_with_a_lead(env: TrackingEnv, lead_s: float):
    """With window_lead_s = episode_s every sample of a plan lies in as many windows (its start as
    often as its middle); without a lead a plan's first samples are in fewer windows."""
    saved = env.cfg
    env.cfg = replace(saved, window_lead_s=lead_s)
    try:
        p, k0, cut = env._draw_clean(20_000, np.array([0]))
    finally:
        env.cfg = saved
    n = env.bank.lengths[0]
    end = np.minimum(n - 1, k0 + env.max_episode_length - cut)  # the last sample + 1 of each window
    assert (p == 0).all() and (k0 >= 0).all() and (end > k0).all() and (cut[k0 > 0] == 0).all()
    cover = np.zeros(n + 1)
    np.add.at(cover, k0, 1.0)
    np.add.at(cover, end, -1.0)
    cover = np.cumsum(cover)[: n - 2]  # windows holding each sample where a window may start
    spread = cover.std() / cover.mean()
    if lead_s:
        assert spread < 0.02, spread  # uniform up to sampling noise
        assert 0.7 < (k0 == 0).mean() < 0.85  # a 4 s plan, a 15 s lead: 750 of 947 starts are at 0
    else:
        assert cover[0] < 0.05 * cover.mean() and spread > 0.3  # windows rarely hold the plan's start


def test_zero_action_is_the_impedance_baseline(env: TrackingEnv):
    """The residual's origin: with a zero action the robot gets the baseline's command unchanged."""
    sent = {}
    step = env.sim.step_tensors

    def spy(q, thrust, dock, tau):
        sent.update(q=q.clone(), thrust=thrust.clone(), dock=dock.clone(), tau=tau.clone())
        return step(q, thrust, dock, tau)

    base = env._base_cmd
    env.sim.step_tensors = spy
    try:
        env.step(torch.zeros(N, env.num_actions))
    finally:
        env.sim.step_tensors = step
    np.testing.assert_array_equal(sent["q"], np.clip(base.joint_targets, env.lower, env.upper))
    np.testing.assert_array_equal(sent["thrust"], base.thrust)
    np.testing.assert_array_equal(sent["dock"], base.dock)
    np.testing.assert_array_equal(sent["tau"], base.joint_torque)


def test_body_collision_penalized_and_terminates(env: TrackingEnv):
    qpos = env.sim.qpos
    qpos[0, 2] = env.desc.body_half_size[2] - 0.01  # body box pressed into the surface
    env.sim.reset(np.array([0]), qpos=qpos[[0]])
    env.k[:] = 0
    _, rew, done, extras = env.step(torch.zeros(N, env.num_actions))
    assert done[0] and not extras["time_outs"][0]
    assert extras["log"]["/reward/body_collision"] <= -200.0 * env.dt / N + 1e-9


BASE = {"lead_base_s": 0.06, "lead_ee_s": 0.02, "dock_tolerance": 0.004, "dock_settle": 2e-4, "hover_taper": 1.0}


@pytest.mark.slow
@pytest.mark.parametrize("base", [None, BASE])
def test_deployed_zero_policy_tracks_exactly_like_its_base(tmp_path, plans, base):
    """Deployment composes the same way: a policy that outputs zeros reproduces its base's run, the
    plain impedance baseline for a policy.json without "base" (policies shipped before it existed)."""
    desc = load_robot("reference")
    save_constant_policy(tmp_path / "policy.pt", torch.zeros(desc.action_size), obs_size(desc.n_arms, desc.n_arms * desc.n_joints, 2))
    meta = {"obs_size": obs_size(desc.n_arms, desc.n_arms * desc.n_joints, 2), "action_size": desc.action_size,
            "robot": desc.name, "joint_action_scale": 0.03, "thrust_action_scale": 4.0, "preview_s": [0.2, 0.5],
            "action_clip": 5.0, "policy_hz": desc.policy_hz, "base_controller": "impedance"}
    if base is not None:
        meta["base"] = base
    (tmp_path / "policy.json").write_text(json.dumps(meta))
    ctl = make_policy_controller(tmp_path)
    assert isinstance(ctl, ResidualPolicyController)
    plan = crawl_plan(desc, T=3.0, dx=0.05)
    a = run_tracking(plan, ctl).summary["mean_error_m"]
    expected = ImpedanceController() if base is None else LeadImpedanceController(LeadOptions.from_json(base))
    assert a == run_tracking(plan, expected).summary["mean_error_m"]
    assert a == run_tracking(plan, make_controller("rl-base", policy=tmp_path)).summary["mean_error_m"]
    if base is not None:  # the base is not the impedance baseline in disguise
        assert a != run_tracking(plan, ImpedanceController()).summary["mean_error_m"]


def test_library_scenarios_are_drawn_reproducibly_and_not_the_cases():
    lib = load_train_config("cpu").env.library
    a, b = draw_scenarios(lib), draw_scenarios(lib)
    assert [x[1]["goal"] for x in a] == [x[1]["goal"] for x in b] and len(a) == lib.n_plans
    for _, sc in a:
        travel = np.hypot(sc["goal"]["base_pos"][0] - sc["start"]["base_pos"][0],
                          sc["goal"]["base_pos"][1] - sc["start"]["base_pos"][1])
        assert lib.distance[0] <= travel <= lib.distance[1]
        assert sc["duration"] in [d + (6.0 if not sc["start"]["docked"] else 0.0) for d in lib.durations]


@pytest.mark.slow
def test_mass_per_world_is_drawn_once_and_kept_across_episodes(plans):
    """`mass_per_world` (the paper config's): each world's mass is drawn at the start and episodes
    reuse it; without it every episode draws its own (A.3)."""
    base = load_train_config("paper").env
    assert base.randomization.mass_per_world
    rz = base.randomization
    kept = TrackingEnv(replace(base, episode_s=0.5), N, plans, n_threads=1, seed=3)
    fresh = TrackingEnv(replace(base, episode_s=0.5, randomization=replace(rz, mass_per_world=False)), N, plans,
                            n_threads=1, seed=3)
    m_kept, m_fresh = kept.mass_scale.clone(), fresh.mass_scale.clone()
    assert m_kept.std() > 0.01  # the worlds differ
    body = kept.sim.body_id
    for _ in range(40):  # 0.8 s: every window of 0.5 s ends at least once
        kept.step(torch.zeros(N, kept.num_actions))
        fresh.step(torch.zeros(N, fresh.num_actions))
    assert torch.equal(kept.mass_scale, m_kept) and not torch.equal(fresh.mass_scale, m_fresh)
    np.testing.assert_allclose(kept.sim.model_field("body_mass")[:, body].numpy(),
                               float(kept.sim.model.body_mass[body]) * m_kept.numpy())


@pytest.mark.parametrize("value", ["-1.0", "16.0"])
def test_window_lead_is_checked(tmp_path, value):
    bad = tmp_path / "bad.toml"
    bad.write_text(f'extends = "cpu"\n\n[env]\nwindow_lead_s = {value}\n')
    with pytest.raises(ConfigError, match="window_lead_s"):
        load_train_config(bad)


def test_a_clean_training_episode_is_the_harness_run_of_its_base(plans):
    """The training MDP and the tracking harness are two loops over one simulator, controller,
    plan bank and error definition: an unrandomized episode from a plan's start with a zero
    residual action steps as `run_tracking` runs the residual's base, and the reward's
    per-step errors are the harness's metric series."""
    cfg = replace(load_train_config("cpu").env, randomize_share=0.0, episode_s=60.0)
    env = TrackingEnv(cfg, 1, plans[:1], n_threads=1, seed=0)
    env._draw_clean = lambda n, eligible=None: (np.zeros(n, int), np.zeros(n, int), np.zeros(n, int))
    env._reset_envs(np.arange(1))
    env._obs = env._observe()
    K = int(env.k_end[0])
    body, ee = [], []
    for _ in range(K):
        _, _, done, extras = env.step(torch.zeros(1, env.num_actions))
        body.append(float(extras["log"]["/track/body_err"]))
        ee.append(float(extras["log"]["/track/ee_err"]))
    assert bool(done[0])  # the window ends with the plan
    s = run_tracking(plans[0], LeadImpedanceController(cfg.base)).series
    d_body = np.linalg.norm(s["achieved_base_pos"] - s["planned_base_pos"], axis=-1)[1:K + 1]
    d_ee = np.linalg.norm(s["achieved_ee_pos"] - s["planned_ee_pos"], axis=-1).mean(-1)[1:K + 1]
    # the same run up to rounding, which the contacts amplify to tens of micrometres over the window
    # (a step's offset in the clock or the targets: the plan's body moves about 0.4 mm a step)
    np.testing.assert_allclose(body, d_body, rtol=0, atol=1e-4)
    np.testing.assert_allclose(ee, d_ee, rtol=0, atol=1e-4)
    assert np.mean(body) == pytest.approx(np.mean(d_body), rel=1e-2) and np.mean(d_body) > 1e-3
    assert np.mean(ee) == pytest.approx(np.mean(d_ee), rel=1e-2)
