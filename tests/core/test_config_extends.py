"""Configs by override: `extends` merges a file's tables over its parent's; loops, missing parents
and bad values are one-line config errors."""

from __future__ import annotations

import dataclasses

import pytest

from spacecrawl.config import merge_tables, resolve_config
from spacecrawl.errors import ConfigError


def test_merge_tables_is_recursive_and_replaces_the_rest():
    base = {"a": 1, "t": {"x": 1, "y": [1, 2]}, "u": {"k": 1}}
    assert merge_tables(base, {"t": {"y": [3]}, "b": 2}) == {"a": 1, "t": {"x": 1, "y": [3]}, "u": {"k": 1}, "b": 2}
    assert base["t"]["y"] == [1, 2]  # the parent is not modified


def test_user_training_config_extends_a_builtin(tmp_path):
    pytest.importorskip("torch")
    from spacecrawl.learn.config import load_train_config

    p = tmp_path / "mine.toml"
    p.write_text('extends = "cpu"\nenvs = 64  # fewer\n\n[ppo]\nlearning_rate = 1e-4  # slower\n')
    mine, cpu = load_train_config(p), load_train_config("cpu")
    assert mine.envs == 64 and mine.ppo.learning_rate == 1e-4
    assert dataclasses.replace(mine, name=cpu.name, envs=cpu.envs, ppo=dataclasses.replace(mine.ppo, learning_rate=3e-4)) == cpu


def test_shipped_configs_hold_only_their_differences():
    pytest.importorskip("torch")
    from spacecrawl.learn.config import load_train_config
    from spacecrawl.learn.rewards import DEFAULT_WEIGHTS

    import tomllib

    for name in ("cpu", "direct"):
        raw = tomllib.loads(resolve_config(name, "training").read_text())
        assert raw["extends"] == "paper" and "body_pos" not in raw["env"].get("rewards", {})
    paper, direct = load_train_config("paper"), load_train_config("direct")
    assert dict(paper.env.reward_weights) == dict(DEFAULT_WEIGHTS) == dict(direct.env.reward_weights)
    assert direct.env.randomization.noise == paper.env.randomization.noise and direct.env.residual is False and direct.envs == 1024


def test_scenario_extends_by_relative_path(tmp_path):
    from spacecrawl.planner.scenario import load_scenario

    (tmp_path / "sub").mkdir()
    (tmp_path / "base.toml").write_text(resolve_config("case1-x", "scenarios").read_text())
    (tmp_path / "sub" / "far.toml").write_text('extends = "../base.toml"\n\n[goal]\nbase_pos = [1.0, 0.2, 0.65]\n')
    far, x = load_scenario(tmp_path / "sub" / "far.toml"), load_scenario("case1-x")
    assert tuple(far.goal_pos) == (1.0, 0.2, 0.65) and far.duration == x.duration


@pytest.mark.parametrize("text,message", [
    ('extends = "nope-not-a-config"\n', "unknown scenario config"),
    ('extends = "missing.toml"\n', "no config file"),
    ('extends = 3\n', "must be a config name"),
    ('extends = "loop.toml"\n', "loops back"),
])
def test_bad_extends_is_one_line(tmp_path, text, message):
    from spacecrawl.planner.scenario import load_scenario

    p = tmp_path / "loop.toml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=message) as e:
        load_scenario(p)
    assert "\n" not in str(e.value)
