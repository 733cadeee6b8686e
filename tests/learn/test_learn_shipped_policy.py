"""The shipped policies (src/spacecrawl/learn/policy/ and policy_paper/) on case1-x: each tracks to
the end with no body collision and no dock break-away, and its mean errors stay under a regression
threshold.

The plan is the case1-x plan of the planner (tests/data/case1-x, as `spacecrawl plan case1-x`
wrote it on 2026-12-13), so that the test does not need a solve, and the thresholds stay tied to
one plan. The thresholds are the errors measured when each policy was shipped (its README) plus
15 %: a change to the simulator, the baseline or the observation that makes a policy track worse
fails here."""

from __future__ import annotations

from pathlib import Path

import pytest

pytest.importorskip("torch")

from spacecrawl.learn.controller import SHIPPED_PAPER_POLICY, SHIPPED_POLICY  # noqa: E402
from spacecrawl.plan.track import load_track_plan  # noqa: E402
from spacecrawl.evaluate.runner import run_tracking  # noqa: E402

PLAN = Path(__file__).parents[1] / "data" / "case1-x"
# m, `spacecrawl track tests/data/case1-x --controller rl` with the shipped policy (learn/policy/README.md)
MEASURED = {"base": 2.07e-3, "LF": 3.12e-3, "LH": 3.50e-3, "RF": 2.83e-3, "RH": 2.81e-3}
# m, the same with --controller rl-paper (learn/policy_paper/README.md): the direct formulation's
# imitation-trained actor, which crawls at mm-level errors (the policy it replaced did not crawl)
MEASURED_PAPER = {"base": 4.25e-3, "LF": 8.39e-3, "LH": 7.10e-3, "RF": 7.05e-3, "RH": 7.12e-3}


@pytest.mark.parametrize("controller, shipped, measured", [("rl", SHIPPED_POLICY, MEASURED),
                                                           ("rl-paper", SHIPPED_PAPER_POLICY, MEASURED_PAPER)])
@pytest.mark.slow
def test_shipped_policy_tracks_case1x_under_its_regression_threshold(controller, shipped, measured):
    assert (shipped / "policy.pt").is_file(), f"no policy shipped in {shipped}"
    res = run_tracking(load_track_plan(PLAN), controller)
    s = res.summary
    assert res.completed and not s["body_collision"] and s["dock_breakaways"] == 0
    for body, err in measured.items():
        assert s["mean_error_m"][body] < 1.15 * err, (body, s["mean_error_m"][body], err)
