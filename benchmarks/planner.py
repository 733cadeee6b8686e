"""Planner benchmark: one JSON line per scenario.

    python benchmarks/planner.py --json [--cases case1-x ...] [--repeats 3]

solve_time_s is the median wall time of `repeats` cold IPOPT solves (default initial guess, no warm
start) on one core, reusing the solver built once for the structure; build_time_s (symbolic
problem) and setup_time_s (nlpsol: derivatives, sparsity) are that one-off cost. The split of the
solve time comes from IPOPT/CasADi statistics: function evaluations (f, g, gradients, Jacobian,
Hessian) versus the rest (IPOPT's own linear algebra, mostly MUMPS).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from spacecrawl.planner.scenario import load_scenario  # noqa: E402
from spacecrawl.planner.solve import solve  # noqa: E402

CASES = ("case1-x", "case1-xy", "case2-approach")
EVALS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")


def bench(name: str, repeats: int, thrusters: bool = True) -> dict:
    sc = load_scenario(name).with_changes(print_level=0, thrusters=None if thrusters else False)
    runs = [solve(sc) for _ in range(repeats)]
    first = runs[0]
    times = [r.solve_s for r in runs]
    med = sorted(runs, key=lambda r: r.solve_s)[len(runs) // 2]
    evals = {k: round(med.timings.get(k, 0.0), 4) for k in EVALS}
    fe = sum(evals.values())
    return {"case": name, "thrusters": thrusters, "status": med.status, "solve_time_s": round(statistics.median(times), 3),
            "solve_times_s": [round(t, 3) for t in times], "iterations": med.iterations, "variables": med.n_x,
            "constraints": med.n_g, "build_time_s": round(first.build_s, 3), "setup_time_s": round(first.setup_s, 3),
            "function_eval_s": round(fe, 3), "ipopt_other_s": round(med.solve_s - fe, 3), "evals_s": evals,
            "cost": med.cost, "max_constraint_violation": med.max_violation,
            "peak_contact_force_N": med.plan.summary["peak_contact_force_N"],
            "rms_base_acc": med.plan.summary["rms_base_acc"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON line per case (the default output)")
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-thrusters", action="store_true")
    a = ap.parse_args(argv)
    for c in a.cases:
        print(json.dumps(bench(c, a.repeats, not a.no_thrusters)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
