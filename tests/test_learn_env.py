"""The RL environment's contract: kinematics agree with MuJoCo, shapes, no NaN, per-env resets,
targets with the paper's gait, and body collision ending an episode with its penalty."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("rsl_rl")

from spacecrawl.learn.config import EnvConfig, load_train_config  # noqa: E402
from spacecrawl.learn.env import SpaceCrawlEnv  # noqa: E402
from spacecrawl.robot.kinematics import NumpyArmKinematics as ArmKinematics  # noqa: E402
from spacecrawl.learn.observations import obs_size  # noqa: E402
from spacecrawl.learn.targets import PlanTargets  # noqa: E402
from spacecrawl.robot import load_robot  # noqa: E402
from spacecrawl.frames import quat_to_matrix
from spacecrawl.sim.engine import BatchSim  # noqa: E402


@pytest.fixture(scope="module")
def env() -> SpaceCrawlEnv:
    cfg = replace(load_train_config("cpu").env, crawl=replace(EnvConfig().crawl, approach_share=0.25))
    return SpaceCrawlEnv(cfg, n_envs=8, n_threads=1, seed=3)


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


def test_shapes_and_no_nan_under_random_actions(env: SpaceCrawlEnv):
    obs = env.get_observations()
    size = obs_size(env.zeta, env.n_dof, len(env.cfg.preview_s))
    assert obs["policy"].shape == (8, size) and obs["critic"].shape == (8, size + 1 + env.zeta)
    assert env.num_actions == 27
    rng = torch.Generator().manual_seed(0)
    for _ in range(300):
        obs, rew, done, extras = env.step(torch.randn(8, 27, generator=rng))
        assert rew.shape == (8,) and done.shape == (8,) and extras["time_outs"].shape == (8,)
        assert torch.isfinite(obs["policy"]).all() and torch.isfinite(obs["critic"]).all()
        assert torch.isfinite(rew).all()
    assert all(k.startswith("/") for k in extras["log"])
    assert "/reward/body_pos" in extras["log"] and "/track/ee_err" in extras["log"]


def test_time_out_ends_episode(env: SpaceCrawlEnv):
    env.episode_length_buf[:] = env.max_episode_length - 1
    env.episode_length_buf[0] = 0
    _, _, done, extras = env.step(torch.zeros(8, 27))
    assert not done[0] and done[1:].all()
    assert extras["time_outs"][1:].all()
    assert "episode" in extras and len(extras["episode"]["body_err"]) == 7
    assert (env.episode_length_buf[1:] == 0).all() and env.episode_length_buf[0] == 1


def test_per_env_reset_touches_only_those_envs(env: SpaceCrawlEnv):
    for _ in range(20):
        env.step(torch.zeros(8, 27))
    before = env.sim.qpos
    t_before = env.t.copy()
    env._reset_envs(np.array([2, 5]))
    after = env.sim.qpos
    keep = [0, 1, 3, 4, 6, 7]
    np.testing.assert_array_equal(before[keep], after[keep])
    np.testing.assert_array_equal(env.t[keep], t_before[keep])
    assert (env.t[[2, 5]] == 0).all()


def test_gait_swings_one_arm_at_a_time(env: SpaceCrawlEnv):
    crawl = ~env.targets.approach
    for t in np.linspace(0.0, 14.9, 150):
        s = env.targets.sample(np.full(env.n, t))
        swinging = (~s.contact[crawl]).sum(axis=1)
        assert swinging.max() <= 1
        assert np.isfinite(s.ee_pos).all()


def test_approach_episodes_start_free_and_land(env: SpaceCrawlEnv):
    ids = np.arange(env.n)
    env.targets.reset(ids, env.sim.base_pos, np.zeros(env.n), env.sim.ee_pos, 0.0, approach=np.ones(env.n, bool))
    s0 = env.targets.sample(np.zeros(env.n))
    s1 = env.targets.sample(np.full(env.n, env.cfg.crawl.approach_s + 0.1))
    assert not s0.contact.any() and s1.contact.all()
    np.testing.assert_allclose(s0.base_pos[:, 2] - s1.base_pos[:, 2], env.cfg.crawl.approach_height, atol=1e-6)


def test_body_collision_penalized_and_terminates(env: SpaceCrawlEnv):
    env._reset_envs(np.arange(env.n))
    qpos = env.sim.qpos
    qpos[0, 2] = env.desc.body_half_size[2] - 0.01  # body box pressed into the surface
    env.sim.reset(np.array([0]), qpos=qpos[[0]])
    env.episode_length_buf[:] = 0
    _, rew, done, extras = env.step(torch.zeros(8, 27))
    assert done[0] and not extras["time_outs"][0]
    assert extras["log"]["/reward/body_collision"] == pytest.approx(-200.0 * env.dt / env.n)


def test_plan_targets_interpolate():
    t = np.array([0.0, 1.0])
    plan = {"t": t, "base_pos": np.array([[0, 0, 0.65], [1, 0, 0.65]]), "base_euler": np.zeros((2, 3)),
            "base_vel": np.zeros((2, 3)), "ee_pos": np.zeros((2, 4, 3)), "contact": np.ones((2, 4), bool)}
    s = PlanTargets.from_plan(plan).sample(np.array([0.25, 2.0]))
    np.testing.assert_allclose(s.base_pos[:, 0], [0.25, 1.0])
    np.testing.assert_allclose(s.base_rot[0], np.eye(3))


def test_target_velocity_and_acceleration_match_positions(env: SpaceCrawlEnv):
    """The feed-forward thrust rests on the targets' acceleration: check it (and the velocity)
    against finite differences of the target positions, for crawl and approach motions."""
    ids = np.arange(env.n)
    appr = np.arange(env.n) % 2 == 0
    env.targets.reset(ids, env.sim.base_pos, np.zeros(env.n), env.sim.ee_pos, 0.5, approach=appr)
    h = 1e-3
    for t in (1.0, 3.3, 9.0):
        s = [env.targets.sample(np.full(env.n, t + k * h)) for k in (-1, 0, 1)]
        vel = (s[2].base_pos - s[0].base_pos) / (2 * h)
        acc = (s[2].base_pos - 2 * s[1].base_pos + s[0].base_pos) / h ** 2
        np.testing.assert_allclose(s[1].base_vel, vel, atol=1e-5)
        np.testing.assert_allclose(s[1].base_acc, acc, atol=1e-3)


def test_untrained_policy_starts_at_the_reference():
    from spacecrawl.learn.rsl_adapter import build_ppo
    cfg = load_train_config("cpu")
    cfg = replace(cfg, envs=4, n_threads=1)
    e = SpaceCrawlEnv(cfg.env, 4, n_threads=1, seed=0)
    alg = build_ppo(e, cfg)
    with torch.inference_mode():
        mean = alg.actor(e.get_observations())  # deterministic output
    assert mean.abs().max() < 0.05  # residual actions: ~0 is the IK reference and the feed-forward thrust
