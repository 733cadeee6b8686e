"""`spacecrawl ship`: a run's export and its record land in the package folder, the shipped copy
runs as the run's own export does, and bad input is refused with one line."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("torch")

from spacecrawl.cli import main  # noqa: E402
from spacecrawl.evaluate.runner import run_tracking  # noqa: E402
from spacecrawl.learn.controller import make_policy_controller  # noqa: E402
from spacecrawl.learn.train import export_latest, train  # noqa: E402
from test_learn_train import synthetic_plans, tiny  # noqa: E402


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("ship") / "run"
    plans = synthetic_plans()
    cfg = tiny(2)
    train(cfg, out, log=lambda s: None, plans=plans)
    export_latest(cfg, out, log=lambda s: None, checkpoint=out / "checkpoints" / "model_1.pt",
                  dest=out / "export_it1", plans=plans)
    return out


@pytest.mark.slow
def test_ship_a_picked_checkpoint_with_its_validation(run, tmp_path, capsys):
    val = tmp_path / "val.jsonl"
    ratios = {"base": 0.9, "LF": 1.0, "LH": 1.0, "RF": 1.0, "RH": 1.0}
    val.write_text("".join(json.dumps({"policy": str(run / e), "rl_over_base": ratios,
                                       "rl_over_impedance": ratios}) + "\n" for e in ("export_it1", "export")))
    dest = tmp_path / "shipped"
    assert main(["ship", str(run), "--export", str(run / "export_it1"), "--validation", str(val),
                 "--dest", str(dest)]) == 0
    info = json.loads((dest / "training.json").read_text())
    assert info["iterations"] == 1 and info["samples"] == 32 and info["seed"] == 1
    assert info["command"].startswith(f"spacecrawl train --config {info['config']} --out {run} --seed 1")
    for f in ("policy.pt", "policy.json", "config.json", "metrics.csv", "curve.png", "validation.jsonl"):
        assert (dest / f).is_file(), f
    assert len((dest / "metrics.csv").read_text().splitlines()) == 2  # header + the picked iteration
    plan = synthetic_plans()[0]
    a = run_tracking(plan, make_policy_controller(dest)).summary["mean_error_m"]
    b = run_tracking(plan, make_policy_controller(run / "export_it1")).summary["mean_error_m"]
    assert a == b


def test_ship_refuses_bad_input(run, tmp_path, capsys):
    assert main(["ship", str(tmp_path / "missing"), "--dest", str(tmp_path / "d")]) == 1
    bad = tmp_path / "bad.jsonl"
    bad.write_text("not json\n")
    assert main(["ship", str(run), "--validation", str(bad), "--dest", str(tmp_path / "d")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("spacecrawl: error: ") for e in err)
    assert not (tmp_path / "d" / "policy.pt").exists()  # nothing written on refusal
