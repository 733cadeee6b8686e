"""Events during a run (evaluate/events.py): a goal change moves the goal in force and a run that
ends away from it is lost; a dock inside an active keep-out is reported and loses the run; a
malformed events file is one line with nothing written."""

from __future__ import annotations

import numpy as np
import pytest

from spacecrawl.cli import main
from spacecrawl.errors import ConfigError
from spacecrawl.evaluate.events import Events, GoalChange, Keepout, load_events, next_touchdown
from spacecrawl.evaluate.runner import run_tracking


@pytest.fixture(scope="module")
def crawl(two_crawls):
    return two_crawls[0]


@pytest.fixture(scope="module")
def clean(crawl):
    return run_tracking(crawl, "impedance")


def _first_swing_arm(plan) -> tuple[str, float]:
    """The arm that swings first and the time its swing starts."""
    lift = [int(np.argmax(~plan.contact[:, i])) if (~plan.contact[:, i]).any() else len(plan.t)
            for i in range(len(plan.arm_names))]
    i = int(np.argmin(lift))
    return plan.arm_names[i], float(plan.t[lift[i]])


def test_a_goal_change_moves_the_goal_in_force_and_loses_a_run_that_ignores_it(crawl, clean):
    moved = run_tracking(crawl, "impedance", events=Events(goal_changes=(GoalChange(1.0, (0.0, 0.3, 0.0)),)))
    e = moved.summary["events"]
    assert np.allclose(e["goal_in_force"], crawl.base_pos[-1] + [0.0, 0.3, 0.0])
    assert e["final_goal_error_m"] == pytest.approx(0.3, abs=0.03) and e["lost"]
    # the same robot motion: the event changes what is scored, not the physics (no replanning)
    assert np.allclose(moved.series["achieved_base_pos"], clean.series["achieved_base_pos"], atol=1e-9)
    late = run_tracking(crawl, "impedance", events=Events(goal_changes=(GoalChange(99.0, (0.0, 0.3, 0.0)),)))
    assert np.allclose(late.summary["events"]["goal_in_force"], crawl.base_pos[-1])
    assert not late.summary["events"]["lost"] and late.summary["events"]["final_goal_error_m"] < 0.05


def test_a_dock_inside_an_active_keepout_is_reported_and_loses_the_run(crawl):
    arm, t_lift = _first_swing_arm(crawl)
    centre = next_touchdown(crawl, arm, 0.0)
    i = crawl.arm_names.index(arm)
    down = int(np.flatnonzero(~crawl.contact[:-1, i] & crawl.contact[1:, i])[0]) + 1
    assert np.allclose(centre, crawl.ee_pos[down, i, :2])  # the arm's planned touchdown
    hit = run_tracking(crawl, "impedance", events=Events(keepouts=(Keepout(0.0, 0.05, arm=arm),)))
    e = hit.summary["events"]
    assert e["lost"] and [d["arm"] for d in e["keepout_docks"]] == [arm]
    assert e["keepout_docks"][0]["t"] > t_lift and e["keepout_docks"][0]["distance_m"] < 0.05
    # the same disc, active only after the touchdown, or a disc nowhere near: no event
    after = run_tracking(crawl, "impedance", events=Events(keepouts=(Keepout(float(crawl.t[-1]), 0.05, arm=None,
                                                                             center=tuple(centre)),)))
    far = run_tracking(crawl, "impedance", events=Events(keepouts=(Keepout(0.0, 0.05, center=(5.0, 5.0)),)))
    for r in (after, far):
        assert r.summary["events"]["keepout_docks"] == [] and not r.summary["events"]["lost"]


@pytest.mark.parametrize("text, message", [
    (None, "no such file"),
    ("[[goal_change]\nt = 1", "malformed TOML"),
    ("[[teleport]]\nt = 1.0\n", "unknown table"),
    ("[[keepout]]\nt = 1.0\nradius = -0.1\ncenter = [0.0, 0.0]\n", "radius must be positive"),
    ("[[keepout]]\nt = 1.0\nradius = 0.1\ncenter = [0.0, 0.0]\narm = \"LF\"\n", "either center"),
    ("[[goal_change]]\nt = nan\nmove = [0.0, 0.3, 0.0]\n", "t must be a finite number"),
    ("[[goal_change]]\nt = 8.0\nmove = [0.0, 0.3]\n", "move must be 3 finite numbers"),
    ("[[goal_change]]\nt = 8.0\nmove = [0.0, 0.3, 0.0]\nspeed = 2\n", "unknown key"),
    ("[[keepout]]\nt = 1.0\nradius = 0.1\narm = \"XX\"\n", "not one of the plan's arms"),
])
def test_a_malformed_events_file_is_one_line_and_writes_nothing(tmp_path, capsys, text, message):
    path = tmp_path / "events.toml"
    if text is not None:
        path.write_text(text)
    out = tmp_path / "run"
    rc = main(["track", "tests/data/case1-x", "--controller", "impedance", "--events", str(path), "--out", str(out),
               "--no-plots"])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and len(err.splitlines()) == 1 and message in err and err.startswith("spacecrawl: error:")
    assert not out.exists()


def test_the_documented_example_loads(tmp_path):
    from spacecrawl.evaluate import events

    doc = events.__doc__
    blocks = [b for b in doc.split("\n\n") if b.startswith("    ")]  # the indented example
    example = "\n".join(line[4:] for b in blocks for line in b.splitlines())
    (tmp_path / "e.toml").write_text(example)
    ev = load_events(tmp_path / "e.toml")
    assert ev.goal_changes == (GoalChange(8.0, (0.0, 0.3, 0.0), 0.0),)
    assert ev.keepouts == (Keepout(4.0, 0.12, arm="LF"),)
    with pytest.raises(ConfigError):
        load_events(tmp_path / "missing.toml")
