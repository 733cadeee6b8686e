"""The direct formulation's imitation warm start (learn/imitation.py): the expert's label is its
own command as a direct action, DAgger fits the actor to it, and a training run with `[imitation]`
records the rounds, checkpoints after them and resumes into PPO."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("rsl_rl")

from spacecrawl.control.interface import RobotState  # noqa: E402
from spacecrawl.control.lead import LeadImpedanceController  # noqa: E402
from spacecrawl.config import resolve_config  # noqa: E402
from spacecrawl.errors import ConfigError  # noqa: E402
from spacecrawl.learn.config import load_train_config  # noqa: E402
from spacecrawl.learn.env import TrackingEnv  # noqa: E402
from spacecrawl.learn.imitation import ImitationConfig, imitate  # noqa: E402
from spacecrawl.plan.bank import PlanBank  # noqa: E402
from spacecrawl.learn.rsl_adapter import build_ppo  # noqa: E402
from spacecrawl.learn.train import train  # noqa: E402

N = 4


def direct_cfg(**env):
    cfg = load_train_config("direct")
    return replace(cfg, envs=N, steps_per_env=8, iterations=1, save_interval=1, n_threads=1,
                   ppo=replace(cfg.ppo, epochs=1, mini_batches=2, critic_warmup=0),
                   env=replace(cfg.env, **env))


def test_the_expert_action_sends_the_expert_command(two_crawls):
    """Stepping the direct env with `expert_action` sends the joint targets and thrust that an
    independent impedance-lead controller computes on the same state."""
    cfg = direct_cfg(randomize_share=0.0)  # noise-free: the expert sees the simulator's state
    env = TrackingEnv(cfg.env, N, two_crawls, n_threads=1, seed=3, sim_model=cfg.sim.model())
    env.attach_expert(cfg.env.base)
    ref = LeadImpedanceController(cfg.env.base)
    bank = PlanBank(two_crawls)
    ref.reset(env.sim, bank)
    st = env.sim.tensors()
    f = lambda x: x.cpu().numpy().astype(float) if x.dtype.is_floating_point else x.cpu().numpy()  # noqa: E731
    ref.reset_envs(np.arange(N), f(st.joint_pos))
    state = RobotState(0.0, *(f(getattr(st, k)) for k in ("base_pos", "base_quat", "base_lin_vel", "base_ang_vel",
                                                          "joint_pos", "joint_vel", "ee_pos", "ee_quat", "docked")))
    targets = bank.targets(env.plan_id.cpu().numpy(), (env.k0 + env.k).cpu().numpy())
    state.t = targets.t
    want = ref.act(state, targets)
    sent = {}
    step = env.sim.step_tensors

    def spy(q, thrust, dock, tau):
        sent.update(q=q.clone(), thrust=thrust.clone())
        return step(q, thrust, dock, tau)

    env.sim.step_tensors = spy
    try:
        env.step(env.expert_action)
    finally:
        env.sim.step_tensors = step
    np.testing.assert_allclose(sent["q"], np.clip(want.joint_targets, env.lower, env.upper), atol=1e-12)
    np.testing.assert_allclose(sent["thrust"], want.thrust, atol=1e-12)
    assert np.abs(want.joint_targets - env.q_nominal).max() > 1e-3  # the expert is not the nominal stance


@pytest.mark.slow
def test_dagger_fits_the_actor_to_the_expert(two_crawls):
    cfg = direct_cfg(randomize_share=0.5)
    env = TrackingEnv(cfg.env, N, two_crawls, n_threads=1, seed=4, sim_model=cfg.sim.model())
    torch.manual_seed(0)
    alg = build_ppo(env, cfg)
    env.attach_expert(cfg.env.base)

    def mse() -> float:
        obs = env.get_observations()
        with torch.inference_mode():
            return float(((alg.actor(obs) - env.expert_action.float()) ** 2).mean())

    before = mse()
    rows = []
    im = imitate(alg, env, ImitationConfig(rounds=3, steps_per_round=32, gradient_steps=300, batch_size=64,
                                           learning_rate=3e-3), cfg.env.base, log=lambda s: None,
                 on_round=rows.append)
    assert env.expert is None  # PPO runs without it
    assert im["samples"] == 3 * 32 * N and [r["iteration"] for r in rows] == [-3, -2, -1]
    assert [r["imitation/actor_acted"] for r in rows] == [False, True, True]
    assert rows[-1]["imitation/mse"] < 0.1 * before  # fitted on the aggregate
    env.attach_expert(cfg.env.base)  # a fresh state, labelled again
    ratio = mse() / before
    print(f"held-out mse ratio {ratio:.3f}")
    assert ratio < 0.8  # fresh states: on 384 samples the fit generalizes only partly


@pytest.mark.slow
def test_a_run_with_imitation_records_the_rounds_and_resumes_into_ppo(tmp_path, two_crawls):
    cfg = replace(direct_cfg(), imitation=ImitationConfig(rounds=2, steps_per_round=8, gradient_steps=2, batch_size=16))
    out = tmp_path / "run"
    train(cfg, out, log=lambda s: None, plans=two_crawls)
    rows = [json.loads(s) for s in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r.get("phase") for r in rows] == ["imitation", "imitation", None]
    assert rows[-1]["samples"] == 2 * 8 * N + N * cfg.steps_per_env  # imitation's samples count
    assert (out / "checkpoints" / "model_0.pt").is_file()
    meta = json.loads((out / "export" / "policy.json").read_text())
    assert meta["samples"] == rows[-1]["samples"]
    train(replace(cfg, iterations=2), out, resume=True, log=lambda s: None, plans=two_crawls)  # no imitation again
    rows = [json.loads(s) for s in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == [-2, -1, 0, 1]


def test_imitation_needs_direct_actions(tmp_path):
    text = resolve_config("cpu", "training").read_text()
    p = tmp_path / "bad.toml"
    p.write_text(text + "\n[imitation]\nrounds = 2\n")
    with pytest.raises(ConfigError, match="imitation.rounds"):
        load_train_config(p)
