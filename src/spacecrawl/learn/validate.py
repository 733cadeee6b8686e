"""Score a policy against the impedance baseline on library plans (the training distribution,
not the evaluation cases): the ratio of mean tracking errors per body, < 1 is better.

    python -m spacecrawl.learn.validate POLICY [--library DIR] [--plans N]

Prints one JSON line. Used to follow a run by its checkpoints (`spacecrawl train --export-only`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from spacecrawl.errors import SpacecrawlError


def validate(policy: str | Path, library: str | Path, n_plans: int = 8) -> dict:
    from spacecrawl.control.policy import make_policy_controller
    from spacecrawl.evaluate.plan_view import load_track_plan
    from spacecrawl.evaluate.runner import run_tracking

    dirs = sorted(Path(library).glob("plan_*"))[:n_plans]
    if not dirs:
        raise SpacecrawlError(f"no library plans in {library}")
    ratios = []
    for d in dirs:
        plan = load_track_plan(d)
        base = run_tracking(plan, "impedance").summary["mean_error_m"]
        rl = run_tracking(plan, make_policy_controller(policy)).summary["mean_error_m"]
        ratios.append({k: rl[k] / base[k] for k in rl})
    return {"policy": str(policy), "plans": len(dirs),
            "rl_over_impedance": {k: round(float(np.mean([r[k] for r in ratios])), 3) for k in ratios[0]}}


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
