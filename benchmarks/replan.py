"""Replanning benchmark: one JSON line per plan, the solve times of the replans the changes catalog makes.

    python benchmarks/replan.py [--repeats 3]

For each plan (`tests/data/case1-x`, whose replanner solves case1-x again, and a fresh solve of
case1-x, whose replanner starts from that solve and its multipliers) it times, `repeats` times each:
- goal_change: the catalog's `goal-change`, the goal moved 0.3 m in +y at 8 s, replanned from the
  plan's own state to the end (planner/replan.py `Replanner.set_goal`);
- keepout: the catalog's `keepout`, 12 cm on LF's first touchdown announced 3.5 s ahead, replanned
  until it rejoins (`Replanner.set_keepouts`);
- rejoin: a 2 cm offset in x at 4, 8 and 12 s, the periodic replan that rejoins 3 s on.
Each kind's median seconds and iterations, the events' median and 90th percentile (the events are
the replans the catalog makes: `docs/faults.md`), and the same over reference_s, benchmarks/planner.py's
yardstick measured in the same run: this machine's speed drifts by 2x within a sitting, so compare
the *_over_reference ratios across runs, not the seconds.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from planner import reference_seconds  # noqa: E402  the yardstick, shared with the planner benchmark

from spacecrawl.evaluate.events import next_touchdown  # noqa: E402
from spacecrawl.evaluate.faults import GoalChangeFault, KeepoutFault  # noqa: E402
from spacecrawl.plan.file import load_plan  # noqa: E402
from spacecrawl.planner.replan import MeasuredState, Replanner, replanner_for, scenario_of  # noqa: E402
from spacecrawl.planner.solve import solve  # noqa: E402

DATA = Path(__file__).resolve().parent.parent / "tests" / "data" / "case1-x"
REJOIN_AT, REJOIN_OFFSET = (4.0, 8.0, 12.0), (0.02, 0.0, 0.0)


def state_of(plan, t: float, offset=(0.0, 0.0, 0.0)) -> MeasuredState:
    """The plan's own state at t (the body offset by `offset`), its planned docks."""
    i = int(round(t * 100))
    return MeasuredState(t=t, base_pos=plan.base_pos[i] + np.asarray(offset), base_euler=plan.base_euler[i],
                         base_vel=plan.base_vel[i], base_omega=plan.base_omega[i],
                         docked=plan.contact[i].astype(bool), ee_pos=plan.ee_pos[i])


def time_replans(rp: Replanner, plan, repeats: int) -> dict[str, list[tuple[int, float, bool]]]:
    goal = GoalChangeFault().events(plan).goal_changes[0]  # the catalog's events on this plan
    keep = KeepoutFault().events(plan).keepouts[0]
    t_keep = round(keep.t, 1)
    centre = next_touchdown(plan, keep.arm, t_keep)
    out: dict[str, list] = {"goal_change": [], "keepout": [], "rejoin": []}
    for _ in range(repeats):
        rp.restart()
        rp.set_goal(np.array(rp.sc.goal_pos) + goal.move, rp.sc.goal_euler, since=goal.t)
        r = rp.replan(state_of(plan, goal.t), to_end=True, max_iter=100)
        out["goal_change"].append((r.iterations, r.solve_s, r.success))
        rp.restart()
        rp.set_keepouts(np.array([[*centre, keep.radius]]))
        r = rp.replan(state_of(plan, t_keep), to_end=True, max_iter=100)
        out["keepout"].append((r.iterations, r.solve_s, r.success))
        for t in REJOIN_AT:
            rp.restart()
            r = rp.replan(state_of(plan, t, REJOIN_OFFSET))
            out["rejoin"].append((r.iterations, r.solve_s, r.success))
    return out


def row(name: str, times: dict, ref: float) -> dict:
    out = {"plan": name, "reference_s": round(ref, 3)}
    for kind, runs in times.items():
        s = np.array([t for _, t, _ in runs])
        out.update({f"{kind}_s": round(float(np.median(s)), 3),
                    f"{kind}_iterations": int(np.median([i for i, _, _ in runs])),
                    f"{kind}_solved": f"{sum(ok for *_, ok in runs)}/{len(runs)}",
                    f"{kind}_over_reference": round(float(np.median(s)) / ref, 2)})
    events = np.array([t for kind in ("goal_change", "keepout") for _, t, _ in times[kind]])
    out.update({"events_median_s": round(float(np.median(events)), 3),
                "events_p90_s": round(float(np.percentile(events, 90)), 3),
                "events_median_over_reference": round(float(np.median(events)) / ref, 2)})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    a = ap.parse_args(argv)
    stored = load_plan(DATA)
    fresh = solve(scenario_of(stored))
    for name, rp, plan in (("tests/data/case1-x", replanner_for(stored), stored),
                           ("case1-x solved now", Replanner.from_result(scenario_of(stored), fresh), fresh.plan)):
        ref = reference_seconds()
        print(json.dumps(row(name, time_replans(rp, plan, a.repeats), ref)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
