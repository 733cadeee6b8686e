"""Batched tracking against one run per plan, measured in the same process: the wall time of
tracking P library plans with a controller as one batch (`run_tracking_batch`, what `validate`
runs) and as P single runs (`run_tracking`, what it ran before), and the largest relative
difference of their mean errors.

    python benchmarks/validate_batch.py --library out/library_val --plans 16 [--controller impedance rl]

Prints one JSON line per controller: {"controller", "plans", "single_s", "batch_s", "speedup",
"max_rel_error_diff"} (medians over --repeat; the ratio is the same-run reference).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--library", type=Path, default=Path("out/library_val"))
    ap.add_argument("--plans", type=int, default=16)
    ap.add_argument("--controller", nargs="+", default=["impedance", "rl"])
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args()

    from spacecrawl.evaluate.controllers import make_controller
    from spacecrawl.evaluate.runner import run_tracking, run_tracking_batch
    from spacecrawl.plan.track import load_track_plan

    plans = [load_track_plan(d) for d in sorted(args.library.glob("plan_*"))[: args.plans]]
    if not plans:
        raise SystemExit(f"no plans in {args.library}")
    for name in args.controller:
        single_t, batch_t = [], []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            single = [run_tracking(p, make_controller(name)).summary["mean_error_m"] for p in plans]
            single_t.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            batch = [r.summary["mean_error_m"] for r in run_tracking_batch(plans, make_controller(name))]
            batch_t.append(time.perf_counter() - t0)
        diff = max(abs(b[k] - s[k]) / s[k] for s, b in zip(single, batch) for k in s)
        s, b = statistics.median(single_t), statistics.median(batch_t)
        print(json.dumps({"controller": name, "plans": len(plans), "single_s": round(s, 2), "batch_s": round(b, 2),
                          "speedup": round(s / b, 2), "max_rel_error_diff": float(f"{diff:.3g}")}), flush=True)


if __name__ == "__main__":
    main()
