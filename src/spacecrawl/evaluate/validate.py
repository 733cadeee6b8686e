"""Score a policy against the impedance baseline and against its own base (a zero residual,
`rl-base`) on library plans (the training distribution, not the evaluation cases): ratios of mean
tracking errors per body, < 1 is better; mean and worst over the plans; and the number of
(plan, body) cells in which the policy is worse than impedance, which is how the goal
("below both baselines for every body") reads on the library.

    spacecrawl validate POLICY [POLICY ...] [--library DIR] [--plans N] [--out FILE]

Prints one JSON line per policy (and writes them to --out). Used to pick a run's checkpoint
(exported with `spacecrawl train --export-only --checkpoint ...`) on a held-out library
(`python -m spacecrawl.learn.plan_library out/library_val --seed 1 --plans 16`), never on the training
plans nor on the evaluation cases.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from spacecrawl.errors import SpacecrawlError


def validate(policy: str | Path, library: str | Path, n_plans: int = 8) -> dict:
    """One policy's scores on the first n_plans plans of a library."""
    return validate_many([policy], library, n_plans)[0]


def validate_many(policies: list[str | Path], library: str | Path, n_plans: int = 8,
                  on_result=None, cache: str | Path | None = None) -> list[dict]:
    """Several policies (e.g. one run's checkpoints) on the same plans: impedance is tracked once
    per plan, and each distinct base (policy.json "base") once per plan. on_result(dict) sees
    each policy's scores as they come. cache: a JSON file that keeps the baselines' errors between
    calls (keyed by plan and base; delete it when the simulator or the controllers change)."""
    from spacecrawl.control.track_plan import load_track_plan
    from spacecrawl.evaluate.runner import run_tracking
    from spacecrawl.learn.controller import make_base_controller, make_policy_controller, resolve_policy

    dirs = sorted(Path(library).glob("plan_*"))[:n_plans]
    if not dirs:
        raise SpacecrawlError(f"no library plans in {library}")
    for policy in policies:  # every policy is readable before any work starts
        resolve_policy(policy)
    plans = [load_track_plan(d) for d in dirs]
    store = json.loads(Path(cache).read_text()) if cache and Path(cache).is_file() else {}

    def tracked(plan_dir: Path, key: str, make) -> dict:
        k = f"{plan_dir.resolve()}|{key}"
        if k not in store:
            store[k] = run_tracking(load_track_plan(plan_dir), make()).summary["mean_error_m"]
            if cache:
                Path(cache).write_text(json.dumps(store))
        return store[k]

    imp = [tracked(d, "impedance", lambda: "impedance") for d in dirs]
    bases: dict[str, list[dict]] = {}
    out = []
    for policy in policies:
        key = json.dumps(json.loads(resolve_policy(policy)[1].read_text()).get("base"), sort_keys=True)
        if key not in bases:
            bases[key] = [tracked(d, f"base {key}", lambda: make_base_controller(policy)) for d in dirs]
        over_imp, over_base, above = [], [], []
        for plan_dir, plan, i, b in zip(dirs, plans, imp, bases[key]):
            rl = run_tracking(plan, make_policy_controller(policy)).summary["mean_error_m"]
            over_imp.append({k: rl[k] / i[k] for k in rl})
            over_base.append({k: rl[k] / b[k] for k in rl})
            # which cells, so that a failing one can be tracked again and looked at
            above += [{"plan": plan_dir.name, "body": k, "rl_over_impedance": round(rl[k] / i[k], 3)}
                      for k in rl if rl[k] > i[k]]
        res = {"policy": str(policy), "plans": len(dirs), "cells_above_impedance": len(above),
               "above_impedance": above,
               "cells": len(dirs) * len(over_imp[0]),
               "rl_over_impedance": _stats(over_imp, np.mean), "rl_over_impedance_worst": _stats(over_imp, np.max),
               "rl_over_base": _stats(over_base, np.mean), "rl_over_base_worst": _stats(over_base, np.max),
               "rl_over_base_all": round(float(np.mean([np.mean(list(r.values())) for r in over_base])), 4)}
        meta = json.loads(resolve_policy(policy)[1].read_text())
        res["samples"], res["iteration"] = meta.get("samples"), meta.get("iteration")
        if on_result is not None:
            on_result(res)
        out.append(res)
    return out


def _stats(ratios: list[dict], how) -> dict:
    return {k: round(float(how([r[k] for r in ratios])), 3) for k in ratios[0]}
