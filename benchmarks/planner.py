"""Planner benchmark: one JSON line per scenario.

    python benchmarks/planner.py --json [--cases case1-x ...] [--repeats 3] [--no-first-plan]

warm_near_* and warm_far_* are the plan memory's (planner/memory.py): the case's goal moved by NEAR
(12 cm, 6 cm, 0.06 rad) and FAR (30 cm, 20 cm), solved from the case's remembered solution and cold;
warm_near_over_cold is its IPOPT time over the case's cold solve; first_plan_near_from_shipped_s
is `spacecrawl plan NEAR --no-plots` in a fresh process with only the shipped memory (a fresh install),
and _over_reference the same in yardsticks (reference_s below).

first_plan_* is what a user waits for: `spacecrawl plan CASE --cold --no-plots` in a new process,
wall time and peak memory (the largest of the process and the children it waited for; measured
through a small launcher process, see LAUNCH): with an empty user cache (first_plan_default_s: the
symbolic build and its derivatives) and with the structure's compiled library
(planner/compiled.py) in it (first_plan_compiled_s). first_plan_near_compiled_s is the near
neighbour's `spacecrawl plan --no-plots` with the compiled library and the shipped memory, its
IPOPT seconds first_plan_near_compiled_ipopt_s. Writing each library takes minutes (code
generation and `cc`).

solve_time_s is the median wall time of `repeats` cold IPOPT solves (default initial guess, no warm
start) on one core, reusing the solver built once for the structure; build_time_s (symbolic
problem) and setup_time_s (the derivative functions of planner/derivatives.py and the IPOPT
solver) are that one-off cost. The split of the solve time comes from IPOPT/CasADi statistics:
function evaluations (f, g, gradients, Jacobian, Hessian) versus the rest (ipopt_other_s), and of
that rest, from IPOPT's own timing statistics (written to a log file through [solver.ipopt]):
linear_algebra_s, the primal-dual system solves (MUMPS factorizations and solves), of which
backsolve_s the solves alone.

reference_s is the machine's yardstick, measured before each case: the median IPOPT wall time (MUMPS,
exact Hessian) of a fixed synthetic optimal-control NLP built with CasADi alone, none of spacecrawl's
code (REFERENCE). These machines' speed drifts by 2x between days and within a sitting, so compare
solve_over_reference and first_plan_over_reference across runs, not the seconds.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

os.environ.setdefault("SPACECRAWL_CACHE_DIR", "off")  # the in-process rows measure the set-up itself
from spacecrawl.planner import compiled  # noqa: E402
from spacecrawl.planner.scenario import load_scenario  # noqa: E402
from spacecrawl.planner.solve import solve  # noqa: E402

# no background compilation beside the timings: the libraries the rows need are written in place
compiled.build_in_background = lambda key, sc: False

CASES = ("case1-x", "case1-xy", "case2-approach", "crawl-3m")
EVALS = ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l")


# The yardstick NLP: 200 stages of x+ = A x + B u + 0.01 sin(x) with 20 states and 10 controls, a
# quadratic cost and 12 two-sided rows a stage; 6 IPOPT iterations, about 0.5 s on this machine.
REFERENCE = {"stages": 200, "states": 20, "controls": 10, "rows": 12, "seed": 0}


def reference_seconds(repeats: int = 5) -> float:
    """Median wall time of IPOPT on the REFERENCE NLP (its solver built once, outside the timing)."""
    import time

    import casadi as ca
    import numpy as np

    N, nx, nu, ni = (REFERENCE[k] for k in ("stages", "states", "controls", "rows"))
    rng = np.random.default_rng(REFERENCE["seed"])
    A = np.eye(nx) + 0.01 * rng.standard_normal((nx, nx))
    B = 0.1 * rng.standard_normal((nx, nu))
    C = rng.standard_normal((ni, nx)) / np.sqrt(nx)
    X, U = ca.SX.sym("x", nx, N + 1), ca.SX.sym("u", nu, N)
    g = [X[:, 0] - 0.1]
    lbg, ubg = [np.zeros(nx)], [np.zeros(nx)]
    f = ca.sumsqr(X[:, N])
    for k in range(N):
        g += [X[:, k + 1] - (ca.mtimes(A, X[:, k]) + ca.mtimes(B, U[:, k]) + 0.01 * ca.sin(X[:, k])),
              ca.mtimes(C, X[:, k]) + 0.05 * ca.dot(X[:, k], X[:, k])]
        lbg += [np.zeros(nx), -np.ones(ni)]
        ubg += [np.zeros(nx), np.ones(ni)]
        f += ca.sumsqr(X[:, k]) + 0.1 * ca.sumsqr(U[:, k]) + 0.01 * ca.dot(X[:nu, k], U[:, k])
    nlp = {"x": ca.vertcat(ca.vec(X), ca.vec(U)), "f": f, "g": ca.vertcat(*g)}
    opts = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.mumps_pivot_order": 5,
            "ipopt.mumps_scaling": 0}
    solver = ca.nlpsol("reference", "ipopt", nlp, opts)
    args = {"x0": 0.0, "lbg": np.concatenate(lbg), "ubg": np.concatenate(ubg)}
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        solver(**args)
        times.append(time.perf_counter() - t0)
    if not solver.stats()["success"]:
        raise SystemExit("the reference NLP did not solve: the yardstick is broken")
    return statistics.median(times)


def ipopt_timing(log: str) -> list[dict[str, float]]:
    """Per IPOPT call in an IPOPT log file: the wall seconds of the primal-dual system solves and
    of the back-solves among them (print_timing_statistics)."""
    calls, cur = [], {}
    for line in open(log, encoding="utf-8", errors="replace"):
        key = line.strip().split(".", 1)[0]
        if key in ("PDSystemSolverTotal", "LinearSystemBackSolve") and "wall:" in line:
            cur[key] = float(line.rsplit("wall:", 1)[1].strip(" )\n"))
        if line.startswith("EXIT:"):
            calls.append(cur)
            cur = {}
    return calls


def bench(name: str, repeats: int, thrusters: bool = True) -> dict:
    sc = load_scenario(name).with_changes(print_level=0, thrusters=None if thrusters else False)
    log = tempfile.NamedTemporaryFile(suffix=".ipopt.log", delete=False).name
    timing = (("output_file", log), ("file_print_level", 3), ("file_append", "yes"), ("print_timing_statistics", "yes"))
    sc = dataclasses.replace(sc, solver=dataclasses.replace(sc.solver, ipopt=sc.solver.ipopt + timing))
    runs = [solve(sc) for _ in range(repeats)]
    calls = ipopt_timing(log)
    os.unlink(log)
    first = runs[0]
    times = [r.solve_s for r in runs]
    med = sorted(runs, key=lambda r: r.solve_s)[len(runs) // 2]
    evals = {k: round(med.timings.get(k, 0.0), 4) for k in EVALS}
    fe = sum(evals.values())
    n_calls = [len(r.plan.summary.get("stages", [None])) for r in runs]  # a staged solve is two IPOPT calls
    k = next(i for i, r in enumerate(runs) if r is med)
    med_calls = calls[sum(n_calls[:k]):sum(n_calls[:k + 1])]
    return {"case": name, "thrusters": thrusters, "status": med.status, "solve_time_s": round(statistics.median(times), 3),
            "solve_times_s": [round(t, 3) for t in times], "iterations": med.iterations, "variables": med.n_x,
            "constraints": med.n_g, "build_time_s": round(first.build_s, 3), "setup_time_s": round(first.setup_s, 3),
            "function_eval_s": round(fe, 3), "ipopt_other_s": round(med.solve_s - fe, 3), "evals_s": evals,
            "linear_algebra_s": round(sum(c.get("PDSystemSolverTotal", 0.0) for c in med_calls), 3),
            "backsolve_s": round(sum(c.get("LinearSystemBackSolve", 0.0) for c in med_calls), 3),
            "cost": med.cost, "max_constraint_violation": med.max_violation,
            "peak_contact_force_N": med.plan.summary["peak_contact_force_N"],
            "rms_base_acc": med.plan.summary["rms_base_acc"]}


# A small launcher between this process and `spacecrawl plan`: a child's peak RSS counts the memory
# of the process it was forked from until it execs (Linux keeps the old image's high-water mark), so
# timing the plan straight from this process, grown by its in-process solves, reported this
# process's 1 GB as crawl-3m's peak. The launcher is small; it reports its child's peak.
LAUNCH = ("import json, resource, subprocess, sys, time\n"
          "t0 = time.perf_counter()\n"
          "rc = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)\n"
          "wall = time.perf_counter() - t0\n"
          "peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss\n"
          "print(json.dumps({'rc': rc.returncode, 'wall': wall, 'peak_kb': peak, 'err': rc.stderr.decode()[-300:]}))\n")


def _launch(cmd: list[str], env: dict) -> dict:
    res = json.loads(subprocess.run([sys.executable, "-c", LAUNCH, *cmd], env=env, capture_output=True, text=True,
                                    check=True).stdout)
    if res["rc"] != 0:
        raise SystemExit(f"{' '.join(cmd[2:4])} failed: {res['err'].strip()}")
    return res


_LIBRARIES = tempfile.TemporaryDirectory()  # one compiled library per case, written once per run


def library_cache(sc) -> str:
    """A user cache holding the compiled library of sc's structure (planner/compiled.py), written
    here on first use (a user's is written by a background child after their first plan of the
    structure; minutes of code generation and `cc`). Copy it before writing into it."""
    from spacecrawl.planner.solve import compile_problem, robot_model, structure_key

    root = os.path.join(_LIBRARIES.name, sc.name + ("" if sc.thrusters.enabled else "-nothrust"))
    if not os.path.isdir(root):
        saved = os.environ.get("SPACECRAWL_CACHE_DIR")
        os.environ["SPACECRAWL_CACHE_DIR"] = root
        try:
            comp, _ = compile_problem(sc, symbolic=True)
            compiled.write(compiled.entry_key(structure_key(sc), robot_model(sc.robot)), comp)
        finally:
            os.environ["SPACECRAWL_CACHE_DIR"] = saved if saved is not None else "off"
    return root


def _with_library(sc, dest: str) -> str:
    shutil.copytree(library_cache(sc), dest)
    return dest


def first_plan(name: str, thrusters: bool) -> dict:
    """Wall time and peak RSS (the largest of the process and the children it waited for) of
    `spacecrawl plan --cold` in a fresh process (the plan memory's effect left out): with an empty
    user cache (first_plan_default_s; no background compilation is started, CC points nowhere),
    and with the structure's compiled library in it (first_plan_compiled_s)."""
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for label in ("default", "compiled"):
            cache = os.path.join(tmp, f"cache-{label}")
            if label == "compiled":
                _with_library(load_scenario(name).with_changes(thrusters=None if thrusters else False), cache)
            env = {**os.environ, "SPACECRAWL_CACHE_DIR": cache, "CC": os.path.join(tmp, "no-compiler")}
            cmd = [sys.executable, "-m", "spacecrawl", "plan", name, "--out", os.path.join(tmp, label), "--quiet",
                   "--cold", "--no-plots"]
            if not thrusters:
                cmd.append("--no-thrusters")
            res = _launch(cmd, env)
            out[f"first_plan_{label}_s"] = round(res["wall"], 2)
            out[f"first_plan_{label}_peak_mb"] = round(res["peak_kb"] / 1024, 1)  # KiB on Linux
    return out


NEAR = ((0.12, 0.06, 0.0), 0.06)  # a neighbour's goal: moved (m) and yawed (rad) from the case's
FAR = ((0.30, 0.20, 0.0), 0.0)


def _neighbour(sc, move):
    (dx, dy, dz), dyaw = move
    gx, gy, gz = sc.goal_pos
    r, p, y = sc.goal_euler
    return dataclasses.replace(sc, name=f"{sc.name}-neighbour", goal_pos=(gx + dx, gy + dy, gz + dz),
                               goal_euler=(r, p, y + dyaw))


def warm_rows(name: str, thrusters: bool) -> dict:
    """The plan memory (planner/memory.py): a neighbour NEAR and FAR of the case solved from the
    case's remembered solution, against the same neighbour solved cold; and `spacecrawl plan` of
    the near neighbour in a fresh process with an empty user memory (the shipped one only)."""
    from spacecrawl.planner import memory

    sc = load_scenario(name).with_changes(print_level=0, thrusters=None if thrusters else False)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        saved = os.environ.get("SPACECRAWL_CACHE_DIR")
        os.environ["SPACECRAWL_CACHE_DIR"] = tmp
        try:
            old_shipped, memory.SHIPPED = memory.SHIPPED, Path(tmp) / "none"  # only the case's own entry
            solve(sc)  # remembered
            for label, move in (("near", NEAR), ("far", FAR)):
                nb = _neighbour(sc, move)
                warm, cold = solve(nb), solve(nb, memory=False)
                out.update({f"warm_{label}_s": round(warm.solve_s, 3), f"warm_{label}_iterations": warm.iterations,
                            f"warm_{label}_from": warm.plan.summary.get("warm_start_from"),
                            f"warm_{label}_cold_s": round(cold.solve_s, 3), f"warm_{label}_cold_iterations": cold.iterations,
                            f"warm_{label}_cost_over_cold": round(warm.cost / cold.cost, 5)})
        finally:
            memory.SHIPPED = old_shipped
            if saved is None:
                os.environ.pop("SPACECRAWL_CACHE_DIR", None)
            else:
                os.environ["SPACECRAWL_CACHE_DIR"] = saved
        (dx, dy, dz), dyaw = NEAR
        toml = os.path.join(tmp, "near.toml")
        with open(toml, "w") as f:
            g = sc.goal_pos
            f.write(f'extends = "{name}"\n\n[goal]\nbase_pos = [{g[0] + dx}, {g[1] + dy}, {g[2] + dz}]\n'
                    f"base_euler = [{sc.goal_euler[0]}, {sc.goal_euler[1]}, {sc.goal_euler[2] + dyaw}]\n")
        cmd = [sys.executable, "-m", "spacecrawl", "plan", toml, "--quiet", "--no-plots"]
        if not thrusters:
            cmd.append("--no-thrusters")
        # a fresh install: an empty user cache, the shipped memory only (no background compilation)
        env = {**os.environ, "SPACECRAWL_CACHE_DIR": os.path.join(tmp, "fresh"), "CC": os.path.join(tmp, "no-compiler")}
        out["first_plan_near_from_shipped_s"] = round(_launch([*cmd, "--out", os.path.join(tmp, "n1")], env)["wall"], 2)
        # a user who has planned the structure before: its compiled library, the shipped memory
        env["SPACECRAWL_CACHE_DIR"] = _with_library(load_scenario(name).with_changes(
            thrusters=None if thrusters else False), os.path.join(tmp, "user"))
        res = _launch([*cmd, "--out", os.path.join(tmp, "n2")], env)
        out["first_plan_near_compiled_s"] = round(res["wall"], 2)
        with open(os.path.join(tmp, "n2", "plan.json")) as f:
            summary = json.load(f)
        out["first_plan_near_compiled_ipopt_s"] = round(sum(st["solve_time_s"] for st in summary["stages"]), 3)
        out["first_plan_near_compiled_from"] = summary.get("warm_start_from")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--json", action="store_true", help="print one JSON line per case (the default output)")
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-thrusters", action="store_true")
    ap.add_argument("--no-first-plan", action="store_true", help="skip the fresh-process first_plan_* timings")
    ap.add_argument("--no-warm", action="store_true", help="skip the plan memory's warm_* rows")
    a = ap.parse_args(argv)
    for c in a.cases:
        ref = reference_seconds()
        row = bench(c, a.repeats, not a.no_thrusters)
        if not a.no_first_plan:
            row.update(first_plan(c, not a.no_thrusters))
        if not a.no_warm:
            row.update(warm_rows(c, not a.no_thrusters))
            row["warm_near_over_cold"] = round(row["warm_near_s"] / row["solve_time_s"], 3)
        row.update({"reference_s": round(ref, 3), "solve_over_reference": round(row["solve_time_s"] / ref, 2)})
        if "first_plan_default_s" in row:
            row["first_plan_over_reference"] = round(row["first_plan_default_s"] / ref, 2)
        if "first_plan_near_from_shipped_s" in row:  # a fresh install's neighbour, in yardsticks
            row["first_plan_near_from_shipped_over_reference"] = round(row["first_plan_near_from_shipped_s"] / ref, 2)
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
