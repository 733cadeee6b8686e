"""The reproduction summary gathers plan and tracking results into tables and a figure."""

import json

from spacecrawl.reproduce import plot_tracking_errors, summarize, summary_markdown


def test_summary_collects_plans_and_tracking(tmp_path):
    (tmp_path / "plans" / "case1-x").mkdir(parents=True)
    (tmp_path / "plans" / "case1-x" / "plan.json").write_text(json.dumps({
        "status": "solved", "solve_time_s": 0.8, "iterations": 40, "cost": 1.0, "max_constraint_violation": 1e-9,
        "final_base_pos_error_m": 1e-4, "peak_contact_force_N": 12.5, "rms_base_acc": 3e-3, "thrusters": True}))
    d = tmp_path / "tracking" / "case1-x" / "diffik"
    d.mkdir(parents=True)
    errs = {"base": 0.01, "LF": 0.002, "LH": 0.003, "RF": 0.004, "RH": 0.005}
    d.joinpath("tracking.json").write_text(json.dumps({
        "mean_error_m": errs, "max_error_m": errs, "mean_orientation_error_rad": 0.01, "body_collision": False,
        "dock_breakaways": 0, "peak_dock_force_N": 30.0, "wall_time_s": 3.0}))
    s = summarize(tmp_path, ["case1-x"], ["diffik", "rl"])
    assert s["plans"]["case1-x"]["peak_contact_force_N"] == 12.5
    assert s["tracking"]["case1-x"]["diffik"]["mean_error_m"]["LH"] == 0.003
    assert "rl" not in s["tracking"]["case1-x"]  # missing results are left out, not invented
    md = summary_markdown(s)
    assert "| case1-x | diffik | 1.0e-02 | 2.0e-03 | 3.0e-03 | 4.0e-03 | 5.0e-03 |" in md
    assert "paper RL (Table 5) | 1.5e-02" in md
    plot_tracking_errors(s, tmp_path / "fig.png")
    assert (tmp_path / "fig.png").stat().st_size > 5000


def test_commands_run_side_by_side_with_their_logs_and_failures_reported_together(tmp_path):
    """`reproduce --jobs 2`: every command runs even when one fails, each writes its own log, and
    the failure comes back as one error naming the command."""
    from pathlib import Path

    import pytest

    from spacecrawl.errors import SpacecrawlError
    from spacecrawl.reproduce import _run_all

    plan = str(Path(__file__).parents[1] / "data" / "case1-x")
    todo = [["check", plan], ["robot", "show"], ["check", str(tmp_path / "no-such-plan")]]
    with pytest.raises(SpacecrawlError, match=r"1 of 3 commands failed: 'spacecrawl check .*no-such-plan'"):
        _run_all(todo, 2, tmp_path / "logs")
    logs = {p.name: p.read_text() for p in (tmp_path / "logs").glob("*.log")}
    assert len(logs) == 3
    assert "LF" in logs["robot_show.log"]  # the robot's arms, printed by the child
    assert "error" in logs["check_no-such-plan.log"]
