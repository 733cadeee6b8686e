"""A two-iteration training run that checkpoints, resumes and exports; the exported policy runs
behind the Controller protocol; configs load strictly; `train --seeds` writes one run per seed."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("rsl_rl")

from spacecrawl.errors import ConfigError, SpacecrawlError  # noqa: E402
from spacecrawl.learn.config import load_train_config  # noqa: E402
from spacecrawl.learn.train import train  # noqa: E402
from spacecrawl.robot import load_robot  # noqa: E402


def tiny(iterations: int, targets: str = "plans"):
    cfg = load_train_config("cpu")
    return replace(cfg, envs=4, steps_per_env=8, iterations=iterations, save_interval=1, n_threads=1,
                   ppo=replace(cfg.ppo, epochs=1, mini_batches=2, critic_warmup=0), env=replace(cfg.env, targets=targets))


def synthetic_plans():
    from synthetic_plans import crawl_plan

    desc = load_robot("reference")
    return [crawl_plan(desc, T=3.0, dx=0.05).subsampled(desc.policy_hz)]


@pytest.mark.slow
def test_two_iterations_checkpoint_resume_export(tmp_path):
    out = tmp_path / "run"
    plans = synthetic_plans()
    m = train(tiny(2), out, log=lambda s: None, plans=plans)
    assert m["iteration"] == 1 and m["samples"] == 2 * 4 * 8
    ck = torch.load(out / "checkpoints" / "latest.pt", weights_only=True)
    assert ck["iteration"] == 1
    for f in ("export/policy.pt", "export/policy.onnx", "export/policy.json", "curve.png", "config.json"):
        assert (out / f).is_file(), f
    lines = [json.loads(s) for s in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in lines] == [0, 1]
    assert {"reward/body_pos", "track/body_err", "collect_sps", "update_sps"} <= set(lines[0])

    with pytest.raises(Exception, match="--resume"):
        train(tiny(3), out, log=lambda s: None, plans=plans)
    w_before = ck["alg"]["actor_state_dict"]
    m = train(tiny(3), out, resume=True, log=lambda s: None, plans=plans)
    assert m["iteration"] == 2 and m["samples"] == 3 * 4 * 8
    ck2 = torch.load(out / "checkpoints" / "latest.pt", weights_only=True)
    assert ck2["iteration"] == 2
    assert any(not torch.equal(w_before[k], ck2["alg"]["actor_state_dict"][k]) for k in w_before)
    lines = [json.loads(s) for s in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in lines] == [0, 1, 2]

    # The exported policy behind the Controller protocol: a residual on the impedance baseline.
    from synthetic_plans import crawl_plan
    from spacecrawl.learn.controller import ResidualPolicyController, make_policy_controller
    from spacecrawl.evaluate.runner import run_tracking

    ctl = make_policy_controller(out / "export")
    assert isinstance(ctl, ResidualPolicyController)
    res = run_tracking(crawl_plan(load_robot("reference"), T=2.0, dx=0.05), controller=ctl)
    assert res.completed and np.isfinite(res.series["achieved_base_pos"]).all()

    # An earlier checkpoint exported and shipped: its record stops at its own iteration.
    from spacecrawl.learn.ship import ship
    from spacecrawl.learn.train import export_latest

    torch.save(ck, tmp_path / "ck2.pt")
    export_latest(tiny(3), out, log=lambda s: None, checkpoint=tmp_path / "ck2.pt", dest=tmp_path / "exp2",
                  plans=plans)
    assert json.loads((tmp_path / "exp2" / "policy.json").read_text())["samples"] == 2 * 4 * 8
    info = ship(out, tmp_path / "shipped", export=tmp_path / "exp2")
    assert info["iterations"] == 2 and info["samples"] == 2 * 4 * 8
    assert len((tmp_path / "shipped" / "metrics.csv").read_text().splitlines()) == 1 + 2
    assert (tmp_path / "shipped" / "curve.png").is_file() and (tmp_path / "shipped" / "policy.pt").is_file()


@pytest.mark.slow
def test_critic_warmup_trains_the_critic_alone(tmp_path):
    cfg = tiny(2)
    cfg = replace(cfg, ppo=replace(cfg.ppo, critic_warmup=2))
    out = tmp_path / "run"
    train(cfg, out, log=lambda s: None, plans=synthetic_plans())
    ck = torch.load(out / "checkpoints" / "latest.pt", weights_only=True)["alg"]
    from spacecrawl.learn.rsl_adapter import build_ppo
    from spacecrawl.learn.train import make_env

    torch.manual_seed(cfg.seed)
    fresh = build_ppo(make_env(replace(cfg, envs=1), out, lambda s: None, plans=synthetic_plans()), cfg)
    # the actor is where it started (its observation normalizer still tracks the data); the critic moved
    actor0 = fresh.actor.state_dict()
    for k, v in ck["actor_state_dict"].items():
        if "normalizer" not in k:
            assert torch.equal(v, actor0[k]), k
    critic0 = fresh.critic.state_dict()
    assert any(not torch.equal(v, critic0[k]) for k, v in ck["critic_state_dict"].items() if "normalizer" not in k)


def test_configs_load_and_reject_unknown_keys(tmp_path):
    cpu, paper = load_train_config("cpu"), load_train_config("paper")
    assert paper.policy.actor_hidden == (512, 512, 512) and paper.envs == 8192 and paper.ppo.epochs == 8
    assert cpu.envs < paper.envs and cpu.env.reward_weights["body_collision"] == -200.0
    bad = tmp_path / "bad.toml"
    bad.write_text("envs = 4\n[env.rewards]\nbody_poss = 1.0\n")
    with pytest.raises(ConfigError, match="body_poss"):
        load_train_config(bad)
    assert cpu.env.reward_clip["joint_power"] > 0 and paper.env.reward_clip == {}
    bad.write_text("[env.reward_clip]\njoint_powr = 1.0\n")
    with pytest.raises(ConfigError, match="joint_powr"):
        load_train_config(bad)
    bad.write_text("[env.reward_clip]\njoint_power = -1.0\n")
    with pytest.raises(ConfigError, match="must be > 0"):
        load_train_config(bad)
    bad.write_text("envz = 4\n")
    with pytest.raises(ConfigError, match="envz"):
        load_train_config(bad)


@pytest.mark.slow
def test_policy_runs_in_the_tracking_harness(tmp_path):
    """A policy trained on synthetic crawls (targets = "crawl"), behind the harness, tracks a
    synthetic crawl plan to its end (an untrained policy: only the plumbing is checked here)."""
    pytest.importorskip("spacecrawl.evaluate.runner")
    from spacecrawl.evaluate.runner import run_tracking
    from synthetic_plans import crawl_plan

    out = tmp_path / "run"
    train(tiny(1, targets="crawl"), out, log=lambda s: None)
    plan = crawl_plan(load_robot("reference"), T=2.0, dx=0.05)
    from spacecrawl.learn.controller import ResidualPolicyController, make_policy_controller

    ctl = make_policy_controller(out / "export")
    assert isinstance(ctl, ResidualPolicyController)
    res = run_tracking(plan, controller=ctl)
    assert res.completed
    assert np.isfinite(res.series["achieved_base_pos"]).all()


@pytest.mark.slow
def test_symmetry_augmentation_trains(tmp_path, monkeypatch):
    """With ppo.symmetry every mini-batch carries its mirror image (learn/symmetry.py)."""
    import spacecrawl.learn.symmetry as sym

    sizes = []
    make = sym.augmentation

    def counting(desc, n_preview):
        f = make(desc, n_preview)

        def g(env=None, obs=None, actions=None):
            o, a = f(env=env, obs=obs, actions=actions)
            if o is not None:
                sizes.append((obs.batch_size[0], o.batch_size[0]))
            return o, a
        return g

    monkeypatch.setattr(sym, "augmentation", counting)
    cfg = tiny(1)
    with pytest.raises(SpacecrawlError, match="body action"):  # no mirror for cpu's body action
        train(replace(cfg, ppo=replace(cfg.ppo, symmetry=True)), tmp_path / "refused", log=lambda s: None,
              plans=synthetic_plans())
    cfg = replace(cfg, ppo=replace(cfg.ppo, symmetry=True), env=replace(cfg.env, body_action_scale=(0.0, 0.0)))
    m = train(cfg, tmp_path / "run", log=lambda s: None, plans=synthetic_plans())
    assert m["iteration"] == 0 and np.isfinite(m["loss/value"])
    # one epoch, two mini-batches of 4 envs x 8 steps / 2, each doubled
    assert sizes == [(16, 32), (16, 32)]


@pytest.mark.slow
def test_direct_actions_train_and_deploy_on_the_nominal_stance(tmp_path):
    """The paper's formulation (configs/training/direct.toml): no base controller; the exported
    policy runs behind `--controller rl-paper`, and its zero action is the nominal stance."""
    from spacecrawl.evaluate.controllers import make_controller
    from spacecrawl.evaluate.runner import run_tracking
    from spacecrawl.learn.residual import NominalBase

    cfg = load_train_config("direct")
    cfg = replace(cfg, envs=4, steps_per_env=8, iterations=1, save_interval=1, n_threads=1,
                  ppo=replace(cfg.ppo, epochs=1, mini_batches=2),
                  imitation=replace(cfg.imitation, rounds=0))  # its imitation: tests/test_learn_imitation.py
    out = tmp_path / "run"
    train(cfg, out, log=lambda s: None, plans=synthetic_plans())
    meta = json.loads((out / "export" / "policy.json").read_text())
    assert meta["base_controller"] == "nominal" and not meta["residual"]
    ctrl = make_controller("rl-paper", policy=out / "export")
    assert ctrl.name == "rl-paper" and isinstance(ctrl.base, NominalBase)
    res = run_tracking(synthetic_plans()[0], ctrl)
    assert res.completed
    base = make_controller("rl-base", policy=out / "export")
    stance = run_tracking(synthetic_plans()[0], base)
    q_nom = np.tile(np.asarray(load_robot("reference").nominal_joints), 4)
    np.testing.assert_allclose(stance.series["cmd_joint_targets"], np.broadcast_to(q_nom, stance.series["cmd_joint_targets"].shape))
    assert np.all(stance.series["cmd_thrust"] == 0.0)


def test_export_and_resume_find_the_library_the_run_trained_on(tmp_path):
    """A run trained with --library DIR records DIR in its config.json; exporting or resuming it
    reads those plans instead of solving a new library in OUT/library."""
    from spacecrawl.learn.train import recorded_library

    out, lib = tmp_path / "run", tmp_path / "lib"
    out.mkdir()
    assert recorded_library(out) is None  # no config.json
    (out / "config.json").write_text(json.dumps({"env": {"library": {"directory": str(lib)}}}))
    assert recorded_library(out) is None  # the directory is gone
    lib.mkdir()
    assert recorded_library(out) == lib
    (out / "config.json").write_text("{not json")
    assert recorded_library(out) is None


TINY_TOML = """extends = "cpu"
envs = 4
steps_per_env = 8
iterations = 1
save_interval = 1
n_threads = 1

[ppo]
epochs = 1
mini_batches = 2
critic_warmup = 0

[env.library]
n_plans = 1
"""


@pytest.mark.slow
def test_seeds_train_one_run_folder_each(tmp_path, capsys):
    """`train --seeds 1 2`: one run per seed through the executor (two local workers), each in its
    own OUT/seed_<N> as `train --seed N --out OUT/seed_<N>` writes it, with its log and a line."""
    import shutil

    from spacecrawl.cli import main

    lib = tmp_path / "lib"
    shutil.copytree(Path(__file__).parents[1] / "data" / "crawl-8s", lib / "plan_000")  # a solved library of one plan
    (tmp_path / "tiny.toml").write_text(TINY_TOML)
    out = tmp_path / "runs"
    argv = ["train", "--config", str(tmp_path / "tiny.toml"), "--library", str(lib), "--out", str(out)]
    assert main([*argv, "--seeds", "1", "2", "--jobs", "2"]) == 0
    printed = capsys.readouterr().out
    assert sorted(p.name for p in out.iterdir()) == ["logs", "seed_1", "seed_2"]
    for seed in (1, 2):
        run = out / f"seed_{seed}"
        cfg = json.loads((run / "config.json").read_text())
        assert cfg["seed"] == seed and cfg["env"]["library"]["directory"] == str(lib)
        assert (run / "export" / "policy.json").is_file() and (run / "checkpoints" / "latest.pt").is_file()
        assert "done:" in (out / "logs" / f"seed_{seed}.log").read_text()  # the command's own last line
        assert f"seed {seed}: done in {run}" in printed
    a, b = (torch.load(out / f"seed_{s}" / "checkpoints" / "latest.pt", weights_only=True) for s in (1, 2))
    assert any(not torch.equal(a["alg"]["actor_state_dict"][k], b["alg"]["actor_state_dict"][k])
               for k in a["alg"]["actor_state_dict"])  # two seeds, two trainings
    assert main([*argv, "--seeds", "2", "3"]) == 1  # seed 2's run is there: refused before any training
    assert "already holds a training run" in capsys.readouterr().err and not (out / "seed_3").exists()
