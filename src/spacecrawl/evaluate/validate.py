"""Score a policy against the impedance baseline and against its own base (a zero residual,
`rl-base`) on library plans (the training distribution, not the evaluation cases): ratios of mean
tracking errors per body, < 1 is better; mean and worst over the plans; and the number of
(plan, body) cells in which the policy is worse than impedance, which is how the goal
("below both baselines for every body") reads on the library.

    spacecrawl validate POLICY [POLICY ...] [--library DIR] [--plans N] [--out FILE]

Prints one JSON line per policy (and writes them to --out). Used to pick a run's checkpoint
(exported with `spacecrawl train --export-only --checkpoint ...`) on a held-out library
(`python -m spacecrawl.learn.plan_library out/library_val --seed 1`), never on the training
plans nor on the evaluation cases.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from spacecrawl.errors import SpacecrawlError


def validate(policy: str | Path, library: str | Path, n_plans: int = 8) -> dict:
    from spacecrawl.learn.controller import make_base_controller, make_policy_controller
    from spacecrawl.control.track_plan import load_track_plan
    from spacecrawl.evaluate.runner import run_tracking

    dirs = sorted(Path(library).glob("plan_*"))[:n_plans]
    if not dirs:
        raise SpacecrawlError(f"no library plans in {library}")
    over_imp, over_base, above = [], [], 0
    for d in dirs:
        plan = load_track_plan(d)
        imp = run_tracking(plan, "impedance").summary["mean_error_m"]
        base = run_tracking(plan, make_base_controller(policy)).summary["mean_error_m"]
        rl = run_tracking(plan, make_policy_controller(policy)).summary["mean_error_m"]
        over_imp.append({k: rl[k] / imp[k] for k in rl})
        over_base.append({k: rl[k] / base[k] for k in rl})
        above += sum(rl[k] > imp[k] for k in rl)

    def stats(ratios: list[dict], how) -> dict:
        return {k: round(float(how([r[k] for r in ratios])), 3) for k in ratios[0]}

    return {"policy": str(policy), "plans": len(dirs), "cells_above_impedance": int(above),
            "cells": len(dirs) * len(over_imp[0]),
            "rl_over_impedance": stats(over_imp, np.mean), "rl_over_impedance_worst": stats(over_imp, np.max),
            "rl_over_base": stats(over_base, np.mean), "rl_over_base_worst": stats(over_base, np.max)}
