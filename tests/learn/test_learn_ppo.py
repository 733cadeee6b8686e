"""The trust-region PPO update (learn/ppo.py): its diagnostics equal a hand computation, actor and
critic learn at their own rates, the actor's normalizer stays frozen after imitation, the anchor
pulls towards the imitated actor, and the KL of every update stays under its bound."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("rsl_rl")

from spacecrawl.learn.config import load_train_config  # noqa: E402
from spacecrawl.learn.env import TrackingEnv  # noqa: E402
from spacecrawl.learn.imitation import ImitationConfig  # noqa: E402
from spacecrawl.learn.ppo import action_groups, anchor_loss  # noqa: E402
from spacecrawl.learn.rsl_adapter import build_ppo  # noqa: E402
from spacecrawl.learn.train import rollout, train  # noqa: E402

N = 4


def direct_cfg(**ppo):
    cfg = load_train_config("direct")
    return replace(cfg, envs=N, steps_per_env=8, iterations=1, save_interval=1, n_threads=1,
                   ppo=replace(cfg.ppo, epochs=2, mini_batches=2, critic_warmup=0, critic_warmup_ev=0.0, **ppo))


def collected(cfg, plans, seed=0):
    """An algorithm with one rollout in its storage, returns computed."""
    env = TrackingEnv(cfg.env, N, plans, n_threads=1, seed=seed, sim_model=cfg.sim.model())
    torch.manual_seed(seed)
    alg = build_ppo(env, cfg)
    alg.train_mode()
    rollout(alg, env, env.get_observations(), cfg.steps_per_env)
    with torch.inference_mode():
        alg.compute_returns(env.get_observations())
    return alg, env


@pytest.mark.slow
def test_kl_clip_fraction_and_explained_variance_equal_a_hand_computation(two_crawls):
    cfg = direct_cfg(actor_learning_rate=1e-3, schedule="fixed", kl_stop=0.0)
    alg, _ = collected(cfg, two_crawls)
    st = alg.storage
    obs = st.observations.flatten(0, 1).clone()
    actions = st.actions.flatten(0, 1).clone()
    mu0, std0 = (p.flatten(0, 1).clone() for p in st.distribution_params)
    values, returns = st.values.flatten().clone(), st.returns.flatten().clone()
    out = alg.update()
    with torch.no_grad():
        mu1 = alg.actor(obs)  # the deterministic output: the mean
        std1 = alg.actor.distribution.std_param.clamp(min=1e-6).expand_as(mu1)
        old, new = torch.distributions.Normal(mu0, std0), torch.distributions.Normal(mu1, std1)
        kl = torch.distributions.kl_divergence(old, new).sum(-1).mean()
        ratio = torch.exp(new.log_prob(actions).sum(-1) - old.log_prob(actions).sum(-1))
        clip = ((ratio < 1 - cfg.ppo.clip) | (ratio > 1 + cfg.ppo.clip)).double().mean()
    ev = 1 - float(torch.var(returns.double() - values.double()) / torch.var(returns.double()))
    assert out["kl"] > 0 and out["actor_steps"] == 4  # the actor stepped every mini-batch
    assert out["kl"] == pytest.approx(float(kl), rel=1e-4)
    assert out["clip_fraction"] == pytest.approx(float(clip), abs=1e-9)
    assert out["explained_variance"] == pytest.approx(ev, rel=1e-6)
    assert set(out) >= {"gradient_cosine", "actor_grad_norm", "critic_grad_norm", "std/joints", "std/thrust"}


@pytest.mark.slow
def test_actor_and_critic_learn_at_their_own_rates(two_crawls):
    cfg = direct_cfg(actor_learning_rate=2e-6, critic_learning_rate=5e-4, schedule="adaptive", lr_min=1e-9)
    alg, _ = collected(cfg, two_crawls)
    assert alg.actor_optimizer.param_groups[0]["lr"] == 2e-6
    assert alg.critic_optimizer.param_groups[0]["lr"] == 5e-4
    ids = lambda m: {id(p) for p in m.parameters()}  # noqa: E731
    assert {id(p) for g in alg.actor_optimizer.param_groups for p in g["params"]} == ids(alg.actor)
    assert {id(p) for g in alg.critic_optimizer.param_groups for p in g["params"]} == ids(alg.critic)
    # with the actor frozen (critic warm-up) only the critic moves
    actor0 = [p.detach().clone() for p in alg.actor.parameters()]
    critic0 = [p.detach().clone() for p in alg.critic.parameters()]
    alg.train_actor = False
    out = alg.update()
    assert all(torch.equal(a, b) for a, b in zip(actor0, alg.actor.parameters()))
    assert any(not torch.equal(a, b) for a, b in zip(critic0, alg.critic.parameters()))
    assert out["kl"] == 0.0 and out["actor_lr"] == 0.0 and out["critic_lr"] == 5e-4
    # the KL-adaptive schedule moves the actor's rate, never the critic's
    alg2, _ = collected(cfg, two_crawls, seed=1)
    alg2.update()
    assert alg2.critic_optimizer.param_groups[0]["lr"] == 5e-4
    assert alg2.actor_optimizer.param_groups[0]["lr"] == alg2.learning_rate != 2e-6


@pytest.mark.slow
def test_per_group_exploration_std(two_crawls):
    cfg = direct_cfg()
    cfg = replace(cfg, policy=replace(cfg.policy, init_std=0.03, init_std_thrust=0.25))
    alg, env = collected(cfg, two_crawls)
    groups = action_groups(env.n_dof, env.num_actions)
    std = alg.actor.distribution.std_param.detach()
    assert torch.allclose(std[groups["joints"]], torch.tensor(0.03)) and len(std[groups["joints"]]) == 24
    assert torch.allclose(std[groups["thrust"]], torch.tensor(0.25)) and len(std[groups["thrust"]]) == 3


@pytest.mark.slow
def test_anchor_gradient_points_at_the_imitation_actor(two_crawls):
    mu = torch.randn(16, 27, requires_grad=True)
    mu_anchor, std = torch.randn(16, 27), torch.full((16, 27), 0.05)
    anchor_loss(mu, std, mu_anchor).backward()
    # d/dmu of mean_n sum_i (mu - a)^2 / (2 std^2) = (mu - a) / (std^2 N): descent moves mu to the anchor
    assert torch.allclose(mu.grad, (mu.detach() - mu_anchor) / (0.05 ** 2 * 16), rtol=1e-5)
    # through the network: updates with only the anchor term bring the actor's mean back to its copy
    cfg = direct_cfg(anchor_weight=1.0, anchor_decay=0, actor_learning_rate=1e-3, schedule="fixed", kl_stop=0.0)
    alg, _ = collected(cfg, two_crawls)
    alg.set_anchor()
    obs = alg.storage.observations.flatten(0, 1)
    with torch.no_grad():
        for p in alg.actor.mlp.parameters():
            p.add_(0.02 * torch.randn_like(p))
        gap0 = float((alg.actor(obs) - alg.anchor(obs)).pow(2).mean())
    alg.storage.advantages = torch.zeros_like(alg.storage.advantages)  # no PPO signal: the anchor alone
    out = alg.update()
    with torch.no_grad():
        gap1 = float((alg.actor(obs) - alg.anchor(obs)).pow(2).mean())
    assert out["anchor"] > 0 and out["anchor_weight"] == 1.0
    assert gap1 < 0.7 * gap0


@pytest.mark.slow
def test_the_anchor_weight_decays_with_actor_updates(two_crawls):
    cfg = direct_cfg(anchor_weight=0.4, anchor_decay=4)
    alg, _ = collected(cfg, two_crawls)
    assert alg.anchor_weight == 0.0  # no anchor set
    alg.set_anchor()
    weights = []
    for _ in range(5):
        weights.append(alg.anchor_weight)
        alg.actor_updates += 1
    assert weights == pytest.approx([0.4, 0.3, 0.2, 0.1, 0.0])


@pytest.mark.slow
def test_a_short_run_from_an_imitation_checkpoint_keeps_kl_under_its_bound_and_the_normalizer_frozen(
        tmp_path, two_crawls):
    """A rate far too large for the std (1e-3 at std 0.02): the KL-bounded step still holds every
    update under kl_stop * desired_kl; the actor's normalizer does not move after imitation (or on
    resume), the critic's does; the metrics log KL per iteration and the export counts both phases."""
    cfg = replace(direct_cfg(actor_learning_rate=1e-3, kl_stop=2.0, desired_kl=0.01, anchor_weight=0.1,
                             anchor_decay=10, freeze_normalizer=True),
                  iterations=3, imitation=ImitationConfig(rounds=2, steps_per_round=8, gradient_steps=20,
                                                          batch_size=16))
    out = tmp_path / "run"
    train(cfg, out, log=lambda s: None, plans=two_crawls)
    ck0 = torch.load(out / "checkpoints" / "model_0.pt", weights_only=True)["alg"]
    train(replace(cfg, iterations=5), out, resume=True, log=lambda s: None, plans=two_crawls)
    ck = torch.load(out / "checkpoints" / "latest.pt", weights_only=True)["alg"]
    for k in ("obs_normalizer._mean", "obs_normalizer._std", "obs_normalizer.count"):
        assert torch.equal(ck["actor_state_dict"][k], ck0["actor_state_dict"][k]), k
    assert not torch.equal(ck["critic_state_dict"]["obs_normalizer._mean"],
                           ck0["critic_state_dict"]["obs_normalizer._mean"])
    assert ck["anchor_state_dict"] is not None
    rows = [json.loads(s) for s in (out / "metrics.jsonl").read_text().splitlines()]
    ppo = [r for r in rows if r.get("phase") != "imitation"]
    assert [r["iteration"] for r in ppo] == [0, 1, 2, 3, 4]
    assert all(0.0 <= r["ppo/kl"] <= 2.0 * 0.01 for r in ppo)
    assert any(r["ppo/kl"] > 0 for r in ppo)  # the actor did learn
    assert all({"ppo/clip_fraction", "ppo/explained_variance", "ppo/gradient_cosine"} <= set(r) for r in ppo)
    meta = json.loads((out / "export" / "policy.json").read_text())
    assert meta["imitation_samples"] == 2 * 8 * N and meta["ppo_samples"] == 5 * N * cfg.steps_per_env


def test_critic_warmup_lasts_until_the_explained_variance_threshold():
    from spacecrawl.learn.train import _warmup_done

    ppo = replace(load_train_config("direct").ppo, critic_warmup=2, critic_warmup_ev=0.9, critic_warmup_max=6)
    assert not _warmup_done(ppo, 1, 0.99)  # the minimum holds
    assert not _warmup_done(ppo, 3, 0.5)
    assert _warmup_done(ppo, 3, 0.95)
    assert _warmup_done(ppo, 6, 0.1)  # the cap
    assert _warmup_done(replace(ppo, critic_warmup_ev=0.0), 2, -1.0)


def test_the_nominal_base_docks_through_the_gate_of_its_base_options(robot):
    """The direct policy's dock gate is [env.base]'s (3 mm here), as the expert's; a policy exported
    before (no "nominal_gate" in policy.json) keeps the baselines' 6 mm gate."""
    from spacecrawl.control.docking import DockGateOptions
    from spacecrawl.control.lead import LeadOptions
    from spacecrawl.learn.controller import base_controller

    zeta = robot.n_arms
    sim = SimpleNamespace(n=1, zeta=zeta, desc=robot, device="cpu")
    target = np.zeros((1, zeta, 3))
    ee = target.copy()
    ee[0, 0, 2] = 0.004  # arm 0 hovers 4 mm above its touchdown point
    state = SimpleNamespace(base_pos=np.zeros((1, 3)), ee_pos=ee, docked=np.zeros((1, zeta), bool))
    contact = np.zeros((1, zeta), bool)
    options = LeadOptions(gate=DockGateOptions(tolerance=0.003, settle=0.0))

    def docks(meta) -> bool:
        base = base_controller(meta)
        base.reset(sim, None)
        base.act(state, SimpleNamespace(t=np.array([0.0]), contact=contact, ee_pos=target))  # swing
        cmd = base.act(state, SimpleNamespace(t=np.array([0.02]), contact=~contact, ee_pos=target))  # touchdown
        return bool(cmd.dock[0, 0])

    meta = {"base_controller": "nominal", "base": dataclasses.asdict(options)}
    assert docks(meta)  # exported before: the 6 mm default gate takes 4 mm
    assert not docks(dict(meta, nominal_gate="base"))  # the base's 3 mm gate waits
