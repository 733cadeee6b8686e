"""learn/antithetic.py and the twin pairs of learn/plan_env.py: twins are common random numbers
(equal actions keep them bitwise equal, randomized starts and sensor noise included, and they end
together), the odd twin explores with the mirrored (held) draw of the even one, and the paired
advantage cancels what the twins share."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("rsl_rl")

from spacecrawl.errors import SpacecrawlError  # noqa: E402
from spacecrawl.learn.antithetic import AntitheticPPO, pair_advantages  # noqa: E402
from spacecrawl.learn.config import load_train_config  # noqa: E402
from spacecrawl.learn.plan_env import PlanTrackingEnv  # noqa: E402
from spacecrawl.learn.rsl_adapter import build_ppo  # noqa: E402
from spacecrawl.learn.train import export_latest, train  # noqa: E402
from test_learn_train import synthetic_plans, tiny  # noqa: E402


def antithetic(cfg, hold: int = 1):
    return replace(cfg, ppo=replace(cfg.ppo, antithetic=True, noise_hold_steps=hold))


def test_pair_advantages_cancel_the_shared_part():
    rng = np.random.default_rng(0)
    shared = torch.from_numpy(rng.normal(0, 5.0, (6, 4, 1)))  # critic error, plan window: the same for twins
    effect = torch.from_numpy(rng.normal(0, 0.1, (6, 4, 1)))  # what each twin's own noise did
    adv = torch.repeat_interleave(shared[:, ::2], 2, 1) + effect
    out = pair_advantages(adv)
    np.testing.assert_allclose(out[:, 0::2], 0.5 * (effect[:, 0::2] - effect[:, 1::2]), atol=1e-12)
    np.testing.assert_allclose(out[:, 1::2], -out[:, 0::2])
    with pytest.raises(ValueError, match="even"):
        pair_advantages(torch.zeros(3, 5, 1))


def test_twins_stay_identical_under_equal_actions_and_end_together():
    cfg = replace(load_train_config("cpu").env, randomize_share=0.7)
    env = PlanTrackingEnv(cfg, 6, synthetic_plans(), n_threads=1, seed=4, paired=True)
    assert any(p.spec is not None for p in env.pert)  # some pairs are randomized (sensor noise on)
    rng = torch.Generator().manual_seed(0)
    ended = 0
    for _ in range(200):  # 4 s, longer than the 3 s plan: windows end and pairs reset
        a = torch.randn(3, 27, generator=rng).repeat_interleave(2, 0)
        obs, rew, done, extras = env.step(a)
        for g in ("policy", "critic"):
            assert torch.equal(obs[g][0::2], obs[g][1::2])
        assert torch.equal(rew[0::2], rew[1::2]) and torch.equal(done[0::2], done[1::2])
        ended += int(done.sum())
    assert ended > 0
    np.testing.assert_array_equal(env.sim.joint_pos[0::2], env.sim.joint_pos[1::2])
    with pytest.raises(SpacecrawlError, match="even number"):
        PlanTrackingEnv(cfg, 5, synthetic_plans(), paired=True)


def test_the_odd_twin_explores_with_the_mirrored_held_draw(tmp_path):
    from spacecrawl.learn.train import make_env

    cfg = antithetic(tiny(1), hold=3)
    env = make_env(cfg, tmp_path, plans=synthetic_plans())
    alg = build_ppo(env, cfg)
    assert isinstance(alg, AntitheticPPO)
    draws = []
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(6):
            a = alg.act(obs)
            mean, std = alg.transition.distribution_params[:2]
            np.testing.assert_allclose(a[1::2] - mean[1::2], -(a[0::2] - mean[0::2]) * std[1::2] / std[0::2],
                                       atol=1e-6)
            alg.actor(obs, stochastic_output=True)
            np.testing.assert_allclose(alg.transition.actions_log_prob, alg.actor.get_output_log_prob(a), atol=1e-5)
            draws.append(((a[0::2] - mean[0::2]) / std[0::2]).clone())
            obs, rew, dones, extras = env.step(a)
            alg.process_env_step(obs, rew, dones, extras)
    assert torch.allclose(draws[0], draws[1], atol=1e-5) and torch.allclose(draws[1], draws[2], atol=1e-5)
    assert not torch.allclose(draws[2], draws[3], atol=1e-3)  # a new draw every 3 steps
    with torch.inference_mode():
        alg.compute_returns(obs)
    adv = alg.storage.advantages
    np.testing.assert_allclose(adv[:, 1::2], -adv[:, 0::2], atol=1e-6)


def test_config_is_checked_and_a_paired_run_trains(tmp_path):
    plans = synthetic_plans()
    cfg = antithetic(tiny(2), hold=4)
    m = train(cfg, tmp_path / "run", log=lambda s: None, plans=plans)
    assert m["iteration"] == 1 and np.isfinite(m["step_reward"])
    # exporting a running antithetic run builds one (unpaired) env
    dest = export_latest(cfg, tmp_path / "run", log=lambda s: None, dest=tmp_path / "ex", plans=plans)
    assert (dest / "policy.pt").is_file()
    with pytest.raises(SpacecrawlError, match="needs ppo.antithetic"):
        build_ppo(PlanTrackingEnv(tiny(1).env, 4, plans), replace(tiny(1), ppo=replace(tiny(1).ppo,
                                                                                         noise_hold_steps=2)))


def test_config_file_errors(tmp_path):
    from spacecrawl.learn.config import load_train_config as load

    src = (tmp_path / "x.toml")
    base = "envs = 4\n[env]\ntargets = \"plans\"\n"
    src.write_text(base + "[ppo]\nnoise_hold_steps = 2\n")
    with pytest.raises(SpacecrawlError, match="noise_hold_steps"):
        load(str(src))
    src.write_text("envs = 5\n[env]\ntargets = \"plans\"\n[ppo]\nantithetic = true\n")
    with pytest.raises(SpacecrawlError, match="antithetic"):
        load(str(src))
    src.write_text(base + "[ppo]\nantithetic = true\nnoise_hold_steps = 8\n")
    assert load(str(src)).ppo.noise_hold_steps == 8
