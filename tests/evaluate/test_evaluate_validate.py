"""`python -m spacecrawl.evaluate.validate`: the ratios it reports are those of the tracking runs."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

pytest.importorskip("torch")

from spacecrawl.learn.controller import SHIPPED_POLICY, make_base_controller, make_policy_controller  # noqa: E402
from spacecrawl.errors import SpacecrawlError  # noqa: E402
from spacecrawl.plan.track import load_track_plan  # noqa: E402
from spacecrawl.evaluate.runner import run_tracking  # noqa: E402
from spacecrawl.evaluate.validate import validate  # noqa: E402

# a short crawl: the test checks what validate reports against the runs, which any plan shows
PLAN = Path(__file__).parents[1] / "data" / "crawl-8s"


@pytest.mark.slow
def test_validate_reports_the_runs_ratios_and_cells_and_caches_the_baselines(tmp_path, monkeypatch):
    import spacecrawl.evaluate.runner as runner
    from spacecrawl.evaluate.validate import validate_many

    (tmp_path / "plan_000").symlink_to(PLAN.resolve())
    cache = tmp_path / "cache.json"
    out = validate_many([SHIPPED_POLICY], tmp_path, 3, cache=cache)[0]
    plan = load_track_plan(PLAN)
    imp = run_tracking(plan, "impedance").summary["mean_error_m"]
    base = run_tracking(plan, make_base_controller(SHIPPED_POLICY)).summary["mean_error_m"]
    rl = run_tracking(plan, make_policy_controller(SHIPPED_POLICY)).summary["mean_error_m"]
    assert out["plans"] == 1 and out["cells"] == 5
    for k in rl:
        assert out["rl_over_impedance"][k] == pytest.approx(rl[k] / imp[k], abs=1e-3)
        assert out["rl_over_base"][k] == pytest.approx(rl[k] / base[k], abs=1e-3)
    assert out["cells_above_impedance"] == sum(rl[k] > imp[k] for k in rl)
    assert out["above_impedance"] == [{"plan": "plan_000", "body": k, "rl_over_impedance": round(rl[k] / imp[k], 3)}
                                      for k in rl if rl[k] > imp[k]]
    with pytest.raises(SpacecrawlError, match="no library plans"):
        validate(SHIPPED_POLICY, tmp_path / "empty")
    with pytest.raises(SpacecrawlError, match="no exported policy"):
        validate_many([tmp_path / "missing"], tmp_path, 1)

    # a second call with the cache tracks only the policy: impedance and its base come from the file
    calls = []
    real = runner.run_tracking_batch

    def counting(plans, controller, *a, **k):
        calls.append(controller)
        return real(plans, controller, *a, **k)

    monkeypatch.setattr(runner, "run_tracking_batch", counting)
    again = validate_many([SHIPPED_POLICY], tmp_path, 1, cache=cache)[0]
    assert len(calls) == 1 and again["rl_over_base"] == out["rl_over_base"]


def test_plan_library_cli_refuses_bad_input(tmp_path, capsys):
    from spacecrawl.learn.plan_library import main as library_main

    assert library_main([str(tmp_path / "lib"), "--config", "nonexistent"]) == 1
    assert library_main([str(tmp_path / "lib"), "--plans", "0", "--seed", "1"]) == 1  # nothing to solve
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("error: ") for e in err)


def test_validation_curves_group_exports_by_run(tmp_path):
    """`spacecrawl validate --plot`: one curve per training run (RUN/export_itN and RUN/export are
    the same run), samples on the x axis."""
    from spacecrawl.evaluate.plots import plot_validation, run_label

    assert run_label("runs/lr3/export_it60") == run_label("runs/lr3/export") == "lr3"
    assert run_label("src/spacecrawl/learn/policy") == "policy"
    rows = [{"policy": "runs/a/export_it60", "samples": 3.9e6, "rl_over_base_all": 1.0003},
            {"policy": "runs/a/export", "samples": 8.4e6, "rl_over_base_all": 0.9857},
            {"policy": "runs/b/export_it60", "samples": 3.9e6, "rl_over_base_all": 0.9942},
            {"policy": "old", "rl_over_base_all": 0.99}]  # no samples recorded: left out
    png = plot_validation(rows, tmp_path / "curves.png")
    assert png.stat().st_size > 5000


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["impedance", "rl"])
def test_a_batch_of_plans_tracks_each_as_its_own_run(controller):
    """Two plans of different lengths in one batched run give each plan's single run: the same
    series length and the same errors (batched float64 controllers; the policy's float32 net may
    differ in the last bits with the batch size)."""
    from spacecrawl.evaluate.controllers import make_controller
    from spacecrawl.evaluate.runner import run_tracking_batch

    full = load_track_plan(PLAN)
    long_ = dataclasses.replace(full._sliced(slice(0, 401)), name="crawl-first-4s")
    short = dataclasses.replace(full._sliced(slice(0, 201)), name="crawl-first-2s")
    both = run_tracking_batch([short, long_], make_controller(controller))
    for plan, res in zip((short, long_), both):
        one = run_tracking(plan, make_controller(controller))
        assert res.plan == plan.name and len(res.series["achieved_base_pos"]) == len(one.series["achieved_base_pos"])
        assert res.completed and one.completed
        for k, v in one.summary["mean_error_m"].items():
            assert res.summary["mean_error_m"][k] == pytest.approx(v, rel=1e-6 if controller == "impedance" else 2e-2)


def test_validate_splits_its_runs_into_contiguous_batches_per_job():
    """--jobs J: at most J contiguous batches of near-equal size, every run in exactly one (the
    batches themselves run on the executor: tests/core/test_executor.py, test_cluster.py)."""
    from spacecrawl.evaluate.validate import _chunks

    runs = list(range(7))
    assert _chunks(runs, 2) == [[0, 1, 2, 3], [4, 5, 6]]
    assert _chunks(runs, 1) == [runs] and _chunks(runs, 0) == [runs]
    assert _chunks(runs[:2], 5) == [[0], [1]]
