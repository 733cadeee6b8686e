"""The training environment on its synthetic target source (learn/crawl_library.py): kinematics
agree with MuJoCo, the crawls have the paper's gait and consistent derivatives, approaches start
free and land, episodes start at a crawl's first sample, and the §5.1.2 curriculum draws only the
plans within its range and grows it on small errors alone."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("rsl_rl")

from spacecrawl.geometry import quat_to_matrix  # noqa: E402
from spacecrawl.learn.config import CurriculumConfig, load_train_config  # noqa: E402
from spacecrawl.learn.crawl_library import crawl_levels, crawl_plans  # noqa: E402
from spacecrawl.learn.env import TrackingEnv  # noqa: E402
from spacecrawl.learn.observations import obs_size  # noqa: E402
from spacecrawl.robot import load_robot  # noqa: E402
from spacecrawl.robot.kinematics import NumpyArmKinematics as ArmKinematics  # noqa: E402
from spacecrawl.sim.engine import BatchSim  # noqa: E402

N = 6
EPISODE_S = 2.0  # short crawls: a few episodes end within a test


def _env_cfg(**curriculum):
    cfg = load_train_config("cpu").env
    crawl = replace(cfg.crawl, episode_s=EPISODE_S, approach_s=1.0, cycle_s=1.6, swing_s=0.3, approach_share=0.25)
    return replace(cfg, episode_s=EPISODE_S, crawl=crawl, randomize_share=0.5,
                   curriculum=replace(CurriculumConfig(), step=0.5, **curriculum))


@pytest.fixture(scope="module")
def crawls():
    cfg = _env_cfg()
    levels = crawl_levels(cfg.crawl, cfg.curriculum.step)
    return crawl_plans(load_robot("reference"), None, cfg.crawl, levels, 4, seed=3)


@pytest.fixture(scope="module")
def env(crawls) -> TrackingEnv:
    plans, levels = crawls
    return TrackingEnv(_env_cfg(), N, plans, n_threads=1, seed=3, levels=levels)


def test_kinematics_match_mujoco():
    desc = load_robot("reference")
    sim = BatchSim(desc, n_envs=3, n_threads=1)
    rng = np.random.default_rng(0)
    qpos = np.tile(sim.q_nominal, (3, 1))
    qpos[:, sim.arm_qadr] += rng.uniform(-0.6, 0.6, (3, sim.n_arm_dof))
    sim.reset(qpos=qpos)
    kin = ArmKinematics(desc)
    ee, normal, _, _ = kin.forward(sim.joint_pos.reshape(3, desc.n_arms, -1))
    RT = sim.base_rotation.swapaxes(-1, -2)
    ee_mj = np.einsum("nij,nkj->nki", RT, sim.ee_pos - sim.base_pos[:, None])
    n_mj = np.einsum("nij,nkj->nki", RT, quat_to_matrix(sim.ee_quat)[..., :, 2])
    np.testing.assert_allclose(ee, ee_mj, atol=1e-9)
    np.testing.assert_allclose(normal, n_mj, atol=1e-9)


def test_ik_reaches_nearby_targets():
    kin = ArmKinematics(load_robot("reference"))
    rng = np.random.default_rng(1)
    q0 = np.tile(kin.q_nominal, (20, 4, 1))
    ee0, n0, _, _ = kin.forward(q0)
    target = ee0 + rng.uniform(-0.1, 0.1, ee0.shape)
    q = kin.ik(q0, target, n0, iters=10)
    ee, _, _, _ = kin.forward(q)
    err = np.linalg.norm(ee - target, axis=-1)
    assert np.median(err) < 1e-3 and err.max() < 0.02


def test_levels_run_from_zero_to_the_ceiling():
    cfg = _env_cfg().crawl
    np.testing.assert_allclose(crawl_levels(cfg, 0.3), [0.0, 0.3, 0.6, 0.9, 1.0])
    np.testing.assert_allclose(crawl_levels(cfg, 0.5), [0.0, 0.5, 1.0])


def test_crawls_are_drawn_from_the_seed_and_stay_within_their_level(crawls):
    plans, levels = crawls
    again, _ = crawl_plans(load_robot("reference"), None, _env_cfg().crawl, np.unique(levels), 4, seed=3)
    other, _ = crawl_plans(load_robot("reference"), None, _env_cfg().crawl, np.unique(levels), 4, seed=4)
    np.testing.assert_array_equal(plans[-1].ee_pos, again[-1].ee_pos)
    assert not np.allclose(plans[-1].ee_pos, other[-1].ee_pos)
    for p, level in zip(plans, levels):
        travel = np.linalg.norm(p.base_pos[-1, :2] - p.base_pos[0, :2])
        assert travel <= level + 1e-9
        p.validate()


def test_gait_swings_one_arm_at_a_time(crawls):
    plans, _ = crawls
    for p in plans:
        landed = p.contact.all(axis=1).argmax()  # an approach flies with every dock open until it lands
        assert (~p.contact[landed:]).sum(axis=1).max() <= 1
        assert (~p.contact[landed:]).any()  # and the arms do step


def test_approaches_start_free_and_land(crawls):
    plans, _ = crawls
    cfg = _env_cfg().crawl
    approach = [p for p in plans if not p.contact[0].any()]
    assert approach, "the seed draws no approach"
    for p in approach:
        k = int(round((cfg.approach_s + 0.05) / p.dt))
        assert p.contact[k].all()
        assert p.base_pos[0, 2] - p.base_pos[k, 2] == pytest.approx(cfg.approach_height, abs=2e-3)


def test_target_velocity_and_acceleration_match_positions():
    """The feed-forward thrust rests on the targets' acceleration: check it (and the velocity)
    against finite differences of the closed-form positions, for crawl and approach motions."""
    from spacecrawl.learn.targets import CrawlTargets

    n, cfg = 8, replace(load_train_config("cpu").env.crawl, episode_s=15.0)
    desc = load_robot("reference")
    sim = BatchSim(desc, n_envs=n, n_threads=1)
    kin = ArmKinematics(desc)
    ee_nom, _, _, _ = kin.forward(kin.q_nominal[None, None].repeat(desc.n_arms, 1))
    targets = CrawlTargets(n, ee_nom[0], sim.surface, cfg, np.random.default_rng(0))
    appr = np.arange(n) % 2 == 0
    targets.reset(np.arange(n), sim.base_pos, np.zeros(n), sim.ee_pos, 0.5, approach=appr)
    h = 1e-3
    for t in (1.0, 3.3, 9.0):
        s = [targets.sample(np.full(n, t + k * h)) for k in (-1, 0, 1)]
        vel = (s[2].base_pos - s[0].base_pos) / (2 * h)
        acc = (s[2].base_pos - 2 * s[1].base_pos + s[0].base_pos) / h ** 2
        np.testing.assert_allclose(s[1].base_vel, vel, atol=1e-5)
        np.testing.assert_allclose(s[1].base_acc, acc, atol=1e-3)


def test_crawl_plans_hold_the_closed_form_rates(crawls):
    plans, _ = crawls
    for p in plans:
        np.testing.assert_allclose(p.base_omega[:, 2], np.gradient(p.base_euler[:, 2], p.t), atol=1e-9)
        R = np.stack([np.cos(p.base_euler[:, 2]), np.sin(p.base_euler[:, 2])], -1)  # body x axis in O
        m = load_robot("reference").total_mass
        np.testing.assert_allclose(p.thrust_body[:, 0], m * np.einsum("ki,ki->k", R, p.base_acc[:, :2]), atol=1e-9)


@pytest.mark.slow
def test_shapes_and_no_nan_under_random_actions(env: TrackingEnv):
    obs = env.get_observations()
    size = obs_size(env.zeta, env.n_dof, len(env.cfg.preview_s), env.spec.body_actions)
    assert obs["policy"].shape == (N, size) and obs["critic"].shape == (N, size + 1 + env.zeta)
    assert env.num_actions == env.desc.action_size + 6  # cpu's 27 plus its body action
    rng = torch.Generator().manual_seed(0)
    for _ in range(150):  # 3 s: every crawl episode ends and resets once or more
        obs, rew, done, extras = env.step(torch.randn(N, env.num_actions, generator=rng))
        assert torch.isfinite(obs["policy"]).all() and torch.isfinite(obs["critic"]).all()
        assert torch.isfinite(rew).all()
    assert extras["log"]["/curriculum/body_range"] == env.curriculum.body_range


def test_episodes_start_at_a_crawls_first_sample_within_the_range(env: TrackingEnv):
    env.curriculum.body_range = 0.5
    env._reset_envs(np.arange(N))
    assert (env.k0 == 0).all() and (env.k == 0).all()
    assert (env.levels[env.plan_id.numpy()] <= 0.5).all()
    assert env.full.all()  # whole crawls: each may judge the curriculum when it ends


@pytest.mark.slow
def test_curriculum_grows_on_small_errors_and_holds_on_large(crawls):
    plans, levels = crawls
    grow = TrackingEnv(_env_cfg(error_threshold=1.0, min_episodes=N), N, plans, n_threads=1, seed=0, levels=levels)
    hold = TrackingEnv(_env_cfg(error_threshold=1e-6, min_episodes=N), N, plans, n_threads=1, seed=0, levels=levels)
    for e in (grow, hold):
        assert e.curriculum.body_range == 0.0
        e._reset_envs(np.arange(N))  # full-length episodes, all at the start range
        for _ in range(e.max_episode_length):
            e.step(torch.zeros(N, e.num_actions))
    assert grow.curriculum.body_range == pytest.approx(0.5)
    assert hold.curriculum.body_range == 0.0
    # the grown range draws from the next level's plans too
    seen = set()
    for _ in range(20):
        grow._reset_envs(np.arange(N))
        seen |= set(levels[grow.plan_id.numpy()].tolist())
    assert seen == {0.0, 0.5}


def test_untrained_policy_starts_at_its_base(env: TrackingEnv):
    from spacecrawl.learn.rsl_adapter import build_ppo

    cfg = replace(load_train_config("cpu"), envs=N, n_threads=1)
    alg = build_ppo(env, cfg)
    with torch.inference_mode():
        mean = alg.actor(env.get_observations())  # deterministic output
    assert mean.abs().max() < 0.05  # residual actions: ~0 is the base controller's command
