"""learn/ensemble.py: the ensemble's action is the mean of its members' actions, it runs in the
tracking harness as any export, and members that disagree on the interface are refused."""

from __future__ import annotations

import json
from dataclasses import replace

import pytest

torch = pytest.importorskip("torch")

from spacecrawl.learn.controller import load_policy, make_policy_controller  # noqa: E402
from spacecrawl.errors import SpacecrawlError  # noqa: E402
from spacecrawl.evaluate.runner import run_tracking  # noqa: E402
from spacecrawl.learn.ensemble import build_ensemble, main  # noqa: E402
from spacecrawl.learn.train import train  # noqa: E402
from test_learn_train import synthetic_plans, tiny  # noqa: E402


@pytest.fixture(scope="module")
def members(tmp_path_factory):
    root = tmp_path_factory.mktemp("ens")
    plans = synthetic_plans()
    out = []
    for seed in (1, 2):
        train(replace(tiny(1), seed=seed), root / f"run{seed}", log=lambda s: None, plans=plans)
        out.append(root / f"run{seed}" / "export")
    return out


def test_the_action_is_the_members_mean(members, tmp_path):
    meta = build_ensemble(members, tmp_path / "ens")
    assert [m["samples"] for m in meta["ensemble"]] == [32, 32] and meta["samples"] == 64
    _, ens = load_policy(tmp_path / "ens")
    nets = [load_policy(m)[1] for m in members]
    obs = torch.randn(5, meta["obs_size"])
    with torch.no_grad():
        a = [n(obs) for n in nets]
        assert not torch.allclose(a[0], a[1])  # different seeds: different networks
        torch.testing.assert_close(ens(obs), 0.5 * (a[0] + a[1]))
    assert (tmp_path / "ens" / "policy.onnx").is_file()
    res = run_tracking(synthetic_plans()[0], make_policy_controller(tmp_path / "ens"))
    assert res.completed and not res.summary["body_collision"]


def test_members_must_share_the_interface(members, tmp_path):
    odd = tmp_path / "odd"
    odd.mkdir()
    (odd / "policy.pt").write_bytes((members[1] / "policy.pt").read_bytes())
    meta = json.loads((members[1] / "policy.json").read_text())
    (odd / "policy.json").write_text(json.dumps({**meta, "joint_action_scale": 0.1}))
    with pytest.raises(SpacecrawlError, match="joint_action_scale"):
        build_ensemble([members[0], odd], tmp_path / "ens")
    with pytest.raises(SpacecrawlError, match="at least two"):
        build_ensemble(members[:1], tmp_path / "ens")
    assert main([str(tmp_path / "ens"), str(members[0]), str(tmp_path / "missing")]) == 1


def test_ship_an_ensemble_with_each_members_record(members, tmp_path):
    from spacecrawl.learn.ship import main as ship_main

    dest = tmp_path / "shipped"
    runs = [m.parent for m in members]
    assert ship_main([f"{runs[0]}:{members[0]}", str(runs[1]), "--dest", str(dest)]) == 0
    info = json.loads((dest / "training.json").read_text())
    assert [m["seed"] for m in info["ensemble"]] == [1, 2] and info["samples"] == 64
    for r in runs:
        for f in ("config.json", "metrics.csv", "curve.png"):
            assert (dest / "members" / r.name / f).is_file()
    assert (dest / "curve.png").is_file() and (dest / "policy.pt").is_file()
    assert json.loads((dest / "policy.json").read_text())["config"] == "ensemble"
    assert ship_main([str(runs[0]), str(runs[0]), "--dest", str(dest)]) == 1  # duplicate member names
