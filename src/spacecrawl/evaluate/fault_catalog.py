"""`spacecrawl faults`: track one plan once per fault of a catalog (evaluate/faults.py: `faults`,
or `changes`) and say which the controller survives: no body collision, no unrecovered dock
break-away, final body error within 5 cm of the plan's end, and under events final error within
5 cm of the goal in force and no dock inside a keep-out. Writes faults.json and faults.md."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from spacecrawl.evaluate.faults import Fault, make_fault
from spacecrawl.evaluate.controllers import make_controller
from spacecrawl.evaluate.runner import run_tracking

FINAL_ERROR_LIMIT_M = 0.05  # final body error a survived run stays within


def unrecovered_breaks(series: dict) -> int:
    """Arms whose dock broke away and that were never docked again afterwards."""
    broken, docked = np.asarray(series["dock_broken"], bool), np.asarray(series["docked"], bool)
    n = 0
    for a in range(broken.shape[1]):
        ks = np.flatnonzero(broken[:, a])
        if len(ks) and not docked[ks[-1] + 1:, a].any():
            n += 1
    return n


def fault_row(fault: Fault, res) -> dict:
    s = res.summary
    extra = {}
    if "replanning" in s:
        r = s["replanning"]
        extra = {"replans": r["count"], "replan_failures": r["failures"], "replan_late": r["late"],
                 "replan_solve_median_s": r["solve_time_median_s"], "replan_solve_max_s": r["solve_time_max_s"],
                 "replan_solve_times_s": [x["solve_time_s"] for x in r["replans"]]}
    lost = unrecovered_breaks(res.series)
    ev = s.get("events")
    if ev is not None:  # the goal in force and the keep-outs decide (evaluate/events.py)
        extra.update({"final_goal_error_m": ev["final_goal_error_m"], "keepout_docks": len(ev["keepout_docks"])})
    ok = (res.completed and not s["body_collision"] and lost == 0
          and s["final_base_error_m"] <= FINAL_ERROR_LIMIT_M and not (ev is not None and ev["lost"]))
    return {"name": fault.name, "description": fault.description, "survived": bool(ok),
            "completed": res.completed, "body_collision": s["body_collision"],
            "dock_breakaways": s["dock_breakaways"], "unrecovered_breakaways": lost,
            "final_base_error_m": s["final_base_error_m"], "mean_error_m": s["mean_error_m"],
            "max_error_m": s["max_error_m"], "peak_dock_force_N": s["peak_dock_force_N"], **extra}


def run_catalog(plan, controller: str, names: list[str], options: dict | None = None,
                on_row=None, replanner=None, replan_hz: float = 0.0, trigger=None, on_run=None,
                seed: int = 0) -> list[dict]:
    """One run per fault (and a fault-free one first); replanner: replan at replan_hz in each;
    on_run(name, result) receives each run's TrackingResult (to save its series)."""
    rows = []
    for name in ["none"] + [n for n in names if n != "none"]:
        fault = Fault() if name == "none" else make_fault(name)
        ctrl = make_controller(controller, **(options or {}))
        res = run_tracking(plan, ctrl, seed=seed, fault=fault, replanner=replanner, replan_hz=replan_hz,
                           replan_trigger=trigger, events=fault.events(plan))
        if on_run is not None:
            on_run(name, res)
        row = fault_row(fault, res)
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return rows


def markdown(rows: list[dict], controller: str, plan: str, replan_hz: float | None = None) -> str:
    how = f", replanning at {replan_hz:g} Hz" if replan_hz else ", no replanning"
    replans = replan_hz is not None and replan_hz > 0
    lines = [f"Faults on {plan}, controller {controller}{how} (survived: no body collision, no unrecovered "
             f"break-away, final body error <= {FINAL_ERROR_LIMIT_M * 100:.0f} cm)", "",
             "| fault | survived | final body error (m) | to the goal in force (m) | keep-out docks | mean body error (m) "
             "| break-aways (unrecovered) | peak dock force (N) |" + (" replans (failed) | median solve (s) |" if replans else ""),
             "|---|---|---|---|---|---|---|---|" + ("---|---|" if replans else "")]
    for r in rows:
        goal = f"{r['final_goal_error_m']:.3g}" if "final_goal_error_m" in r else "-"
        line = (f"| {r['name']} | {'yes' if r['survived'] else 'NO'} | {r['final_base_error_m']:.3g} | {goal} | "
                f"{r.get('keepout_docks', '-')} | {r['mean_error_m']['base']:.3g} | {r['dock_breakaways']} ({r['unrecovered_breakaways']}) | "
                f"{r['peak_dock_force_N']:.1f} |")
        if replans:
            med = r.get("replan_solve_median_s")
            line += f" {r['replans']} ({r['replan_failures']}) | {'-' if med is None else f'{med:.2f}'} |"
        lines.append(line)
    return "\n".join(lines) + "\n"


def write(out: Path, rows: list[dict], controller: str, plan: str, replan_hz: float | None = None,
          plan_dir: str | None = None, seed: int = 0) -> None:
    (out / "faults.json").write_text(json.dumps({"plan": plan, "plan_dir": plan_dir, "controller": controller,
                                                 "replan_hz": replan_hz, "seed": seed, "faults": rows}, indent=2) + "\n")
    (out / "faults.md").write_text(markdown(rows, controller, plan, replan_hz))

