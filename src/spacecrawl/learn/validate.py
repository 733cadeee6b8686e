"""Score a policy against the impedance baseline and against its own base (a zero residual,
`rl-base`) on library plans (the training distribution, not the evaluation cases): ratios of mean
tracking errors per body, < 1 is better; mean and worst over the plans; and the number of
(plan, body) cells in which the policy is worse than impedance, which is how the issue's goal
("below both baselines for every body") reads on the library.

    python -m spacecrawl.learn.validate POLICY [--library DIR] [--plans N]

Prints one JSON line. Used to follow a run by its checkpoints (`spacecrawl train --export-only`).

Pick checkpoints on a held-out library (`python -m spacecrawl.learn.plan_library out/library_val
--seed 1`), not on the training plans: picked on the training library, run J's iteration 140 was
0.992x its base there and 0.999x on the held-out plans (session 5).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from spacecrawl.errors import SpacecrawlError


def validate(policy: str | Path, library: str | Path, n_plans: int = 8) -> dict:
    from spacecrawl.control.policy import make_base_controller, make_policy_controller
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


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy")
    ap.add_argument("--library", default="out/library")
    ap.add_argument("--plans", type=int, default=8)
    a = ap.parse_args()
    try:
        print(json.dumps(validate(a.policy, a.library, a.plans)))
    except SpacecrawlError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(1)
