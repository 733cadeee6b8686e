"""`spacecrawl faults`: track one plan once per fault of the catalog (evaluate/faults.py) and say
which the controller survives: no body collision, no unrecovered dock break-away, final body error
within 5 cm. Writes faults.json and faults.md."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from spacecrawl.evaluate.faults import Fault, make_fault
from spacecrawl.evaluate.runner import make_controller, run_tracking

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
    lost = unrecovered_breaks(res.series)
    ok = (res.completed and not s["body_collision"] and lost == 0
          and s["final_base_error_m"] <= FINAL_ERROR_LIMIT_M)
    return {"name": fault.name, "description": fault.description, "survived": bool(ok),
            "completed": res.completed, "body_collision": s["body_collision"],
            "dock_breakaways": s["dock_breakaways"], "unrecovered_breakaways": lost,
            "final_base_error_m": s["final_base_error_m"], "mean_error_m": s["mean_error_m"],
            "max_error_m": s["max_error_m"], "peak_dock_force_N": s["peak_dock_force_N"]}


def run_catalog(plan, controller: str, names: list[str], options: dict | None = None,
                on_row=None) -> list[dict]:
    rows = []
    for name in ["none"] + [n for n in names if n != "none"]:
        fault = Fault() if name == "none" else make_fault(name)
        ctrl = make_controller(controller, **(options or {}))
        row = fault_row(fault, run_tracking(plan, ctrl, fault=fault))
        rows.append(row)
        if on_row is not None:
            on_row(row)
    return rows


def markdown(rows: list[dict], controller: str, plan: str) -> str:
    lines = [f"Faults on {plan}, controller {controller} (survived: no body collision, no unrecovered "
             f"break-away, final body error <= {FINAL_ERROR_LIMIT_M * 100:.0f} cm)", "",
             "| fault | survived | final body error (m) | mean body error (m) | break-aways (unrecovered) | "
             "peak dock force (N) |", "|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['name']} | {'yes' if r['survived'] else 'NO'} | {r['final_base_error_m']:.3g} | "
                     f"{r['mean_error_m']['base']:.3g} | {r['dock_breakaways']} ({r['unrecovered_breakaways']}) | "
                     f"{r['peak_dock_force_N']:.1f} |")
    return "\n".join(lines) + "\n"


def write(out: Path, rows: list[dict], controller: str, plan: str) -> None:
    (out / "faults.json").write_text(json.dumps({"plan": plan, "controller": controller, "faults": rows}, indent=2)
                                     + "\n")
    (out / "faults.md").write_text(markdown(rows, controller, plan))

