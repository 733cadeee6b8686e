"""The paper's planning studies (§5.2): polynomials per phase (2, 3, 4, 5) and contact phases per
arm (4 vs 6), each run on one scenario, with a figure and a JSON table of the outcomes."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from spacecrawl.paths import write_atomic
from spacecrawl.plan.file import Plan, save_plan
from spacecrawl.planner.plots import study_figure
from spacecrawl.planner.scenario import Scenario
from spacecrawl.planner.solve import solve

STUDIES = {"polys": ("polys_per_phase", (2, 3, 4, 5)), "contacts": ("contacts", (4, 6))}


def step_length(plan: Plan) -> float:
    """Largest EE displacement between consecutive contacts (any arm), m."""
    best = 0.0
    for i in range(len(plan.arm_names)):
        c = plan.contact[:, i].astype(bool)
        edges = np.flatnonzero(np.diff(c.astype(int)) != 0)
        if len(edges) == 0:
            continue
        starts = plan.ee_pos[np.r_[0, edges + 1], i]
        if len(starts) > 1:
            best = max(best, float(np.linalg.norm(np.diff(starts, axis=0), axis=1).max()))
    return best


def run_study(kind: str, sc: Scenario, out_dir: str | Path, values: tuple[int, ...] | None = None,
              log=print) -> list[dict]:
    field, default = STUDIES[kind]
    values = values or default
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    plans, rows = {}, []
    for v in values:
        var = sc.with_changes(**{field: v})
        log(f"study {kind}: {field} = {v} ...")
        r = solve(var, memory=False)  # the study compares cold solves, as the paper's
        p = r.plan
        save_plan(p, d / f"{kind}_{v}")
        label = f"{v} {'polys/phase' if kind == 'polys' else 'contacts'}"
        plans[label] = p
        row = {field: v, "status": r.status, "iterations": r.iterations, "solve_time_s": round(r.solve_s, 3),
               "variables": r.n_x, "constraints": r.n_g, "cost": r.cost,
               "peak_contact_force_N": p.summary["peak_contact_force_N"], "rms_base_acc": p.summary["rms_base_acc"],
               "max_step_length_m": step_length(p),
               "rms_contact_force_N": float(np.sqrt(np.mean(np.sum(p.ee_force ** 2, -1)[p.contact])))}
        rows.append(row)
        log("  " + ", ".join(f"{k}={_fmt(x)}" for k, x in row.items()))
    study_figure(plans, d / f"study_{kind}.png", arm=0, title=f"{sc.name}: {kind} study (arm {p.arm_names[0]})")
    write_atomic(d / f"study_{kind}.json", json.dumps(rows, indent=2) + "\n")  # last: `reproduce --reuse` takes it as done
    return rows


def _fmt(x) -> str:
    return f"{x:.4g}" if isinstance(x, float) else str(x)
