"""Solve a scenario with IPOPT (exact Hessian by default) and sample the result into a Plan.

The NLP solver (symbolic derivatives, sparsity, IPOPT set-up) is built once per problem structure
and cached: a second solve of the same structure only rebuilds the numeric bounds and guess.
A warm start passes a previous solution and its multipliers.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import casadi as ca
import numpy as np

from spacecrawl.errors import SpacecrawlError
from spacecrawl.planner import compiled, heap, memory
from spacecrawl.planner.derivatives import nlp_derivatives
from spacecrawl.planner.formulation import Formulation, build, pack_outputs, robot_model
from spacecrawl.planner.kinematics import omega_np
from spacecrawl.plan.file import SAMPLE_HZ, Plan
from spacecrawl.planner.progress import IterationProgress
from spacecrawl.planner.retarget import retarget
from spacecrawl.planner.scenario import Scenario
from spacecrawl.planner.splines import eval_packed


class MXProblem:
    """The NLP as MX calls of compiled functions (objective, constraints), on symbols made once.

    An IPOPT solver on it takes the derivatives ready-made (nlpsol's grad_f, jac_g, hess_lag
    options: planner/derivatives.py, or the disk cache), so building one costs no differentiation:
    5-15 ms on case1-x (see _nlpsol). Used for every exact-Hessian solver: a plan's, the warm
    start solver of a staged solve, and every replan's (planner/replan.py)."""

    def __init__(self, n_x: int, f_fn: Any, g_fn: Any):
        self.x, self.p = ca.MX.sym("x", n_x), ca.MX.sym("p", 0)
        self.f_fn = f_fn  # kept alive with the solvers
        self.f, self.g = self.f_fn(self.x), g_fn(self.x)

    def solver(self, name: str, opts: dict, g: Any = None) -> Any:
        return _nlpsol(name, {"x": self.x, "f": self.f, "g": self.g if g is None else g}, opts)


class OptionsRejected(RuntimeError):
    """IPOPT refused an option while its solver was built (the caller names the scenario)."""


def _nlpsol(name: str, nlp: dict, opts: dict) -> Any:
    # The problem has no parameters, so no parametric multipliers (calc_lam_p), and nothing reads
    # nlpsol's Lagrangian gradient (no_nlp_grad): its reverse sweep over g made most of a first
    # solver build (case1-x 0.71 -> 0.50 -> 0.006 s); lam_x and lam_g are equal to the last bit.
    opts = {"calc_lam_p": False, "no_nlp_grad": True, **opts}
    try:
        return ca.nlpsol(name, "ipopt", nlp, opts)
    except RuntimeError as e:
        msg = str(e).strip().splitlines()[-1]
        if "IPOPT option" in msg or "Invalid options" in msg or "type mismatch" in msg.lower():
            raise OptionsRejected(msg.split(": ", 1)[-1]) from None
        raise


@dataclass
class Compiled:
    form: Formulation
    solver: Any  # cold start (None until first used, with the exact Hessian)
    pack: Any
    pack_names: list[str]
    g_fn: Any
    setup_s: float  # derivative functions and the IPOPT solver (or the disk cache's load), after the build
    derivatives: dict[str, Any]  # nlpsol's grad_f, jac_g and hess_lag, shared by the warm solver
    source: str  # where the functions came from: "built" (symbolic) or "compiled" (planner/compiled.py)
    lift_fn: Any  # x -> the lifted samples' values (a consistent initial guess for a new pose)
    progress: IterationProgress  # IPOPT's iteration callback, on for solves that show progress
    mx: MXProblem  # the same NLP on MX symbols, for solvers built from `derivatives`
    warm_solvers: dict = dataclasses.field(default_factory=dict)  # (mu_init, max_iter) -> warm-start solver, built on first use
    row_times: Any = None  # x -> each constraint row's sample time (planner/replan.py), built on first use

    def row_time_function(self) -> Any:
        if self.row_times is None:
            self.row_times = self.form.prob.row_time_function()
        return self.row_times


@dataclass
class Result:
    plan: Plan
    status: str
    success: bool
    iterations: int
    cost: float
    max_violation: float
    worst: str
    solve_s: float  # wall time of the IPOPT call
    build_s: float  # building the symbolic problem (0 on a cached structure that reuses it)
    setup_s: float  # derivatives and solver construction (0 when cached in memory)
    timings: dict[str, float]
    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    n_x: int
    n_g: int
    form: Formulation


_CACHE: dict[str, Compiled] = {}


def structure_key(sc: Scenario) -> str:
    """Everything that shapes the symbolic problem; start and goal poses (and the start velocity)
    only enter as bounds."""
    s = dataclasses.replace(sc, start_pos=(0, 0, 0), start_euler=(0, 0, 0), goal_pos=(0, 0, 0),
                            goal_euler=(0, 0, 0), start_vel=(0, 0, 0), start_euler_rate=(0, 0, 0), name="",
                            source="",
                            solver=dataclasses.replace(sc.solver, print_level=0))
    return repr(s)


WARM_MU = 1e-3  # stage 2 (free durations) from stage 1's optimum
MEMORY_MU = 1e-5  # a remembered neighbour's solution: already near the optimum (planner/memory.py)
# planner/memory.py's distance up to which a neighbour of the structure is used, moved to the new
# poses (planner/retarget.py). From case1-x's solution, of 13 goals at 0.5-2.4 (its travel turned by
# 45-180 deg, shortened, moved sideways), 10 solved held + polish in 14-32 iterations against 27-44
# cold, to the cold cost; one in 121 against 108 (1.2 % below the cold cost); two that travel 0.3 /
# 1.0 m further reached the held cap (then cold). The 0.9 before had cut every one beyond it.
MEMORY_MAX_DISTANCE = 3.0
MEMORY_HELD_MAX_ITER = 30  # a held warm stage that needs more has started too far away: solve cold
# beyond it the held-timing warm solve is followed by a free-timing polish: at 0.16 (case1-x's goal
# moved 12 cm, 6 cm and 0.06 rad) the held solve alone ended 0.06 % above the cold optimum in 9
# iterations (the polish: 11 more for -0.08 %); at 0.25 it ended 1.5 % above
POLISH_DISTANCE = 0.2


def ipopt_options(sc: Scenario, warm: bool, mu_init: float = WARM_MU) -> dict:
    so = sc.solver
    # constr_viol_tol stays 1e-6 whatever the optimality tolerance: a plan is as feasible at tol 1e-4
    opts = {"ipopt.max_iter": so.max_iter, "ipopt.tol": so.tol, "ipopt.constr_viol_tol": 1e-6,
            "ipopt.print_level": so.print_level, "ipopt.sb": "yes", "print_time": False,
            "ipopt.hessian_approximation": so.hessian, "ipopt.mumps_pivot_order": so.mumps_pivot_order,
            "ipopt.mumps_scaling": so.mumps_scaling,
            "ipopt.linear_solver": so.linear_solver, "ipopt.fixed_variable_treatment": "make_parameter",
            "ipopt.print_frequency_iter": 1}
    if so.hsllib:
        opts["ipopt.hsllib"] = so.hsllib
    if warm:
        # mu_init 1e-3: stage 2 (free durations) from stage 1's optimum took 29 iterations on case1-x,
        # against 36 at 1e-5 and 42 at 1e-6 (the timing moves the solution more than a tiny mu allows)
        opts.update({"ipopt.warm_start_init_point": "yes", "ipopt.mu_init": mu_init, "ipopt.max_iter": min(so.max_iter, 150),
                     "ipopt.warm_start_bound_push": 1e-6, "ipopt.warm_start_mult_bound_push": 1e-6})
    opts.update({f"ipopt.{k}": v for k, v in so.ipopt})  # [solver.ipopt], after ours
    return opts


def rejected_options(sc: Scenario, why: str) -> SpacecrawlError:
    """The one-line error for IPOPT refusing sc's [solver] settings (an unknown [solver.ipopt] key or
    value, or a linear solver it could not load)."""
    so = sc.solver
    lib = f", hsllib {so.hsllib!r}" if so.hsllib else ""
    return SpacecrawlError(f"{sc.source}: IPOPT rejected the [solver] settings (linear_solver {so.linear_solver!r}{lib}, "
                           f"[solver.ipopt] {dict(so.ipopt)}): {why.rstrip('.')}; `spacecrawl plan --verbose` shows IPOPT's message")


def compile_problem(sc: Scenario, symbolic: bool = False) -> tuple[Compiled, bool]:
    """The cached solver for sc's structure (built on first use). Returns (compiled, was_cached).
    From the structure's compiled library where the user's cache holds one (planner/compiled.py),
    else built symbolically, and then compiled in the background for the next process. symbolic:
    build it symbolically whatever the cache holds (what the library is written from)."""
    structure = structure_key(sc)
    key = structure + f"|print={sc.solver.print_level}"
    hit = _CACHE.get(key)
    if hit is not None and not (symbolic and hit.source == "compiled"):
        return hit, True
    exact = sc.solver.hessian == "exact"
    lib_key = compiled.entry_key(structure, robot_model(sc.robot)) if exact else ""
    entry = compiled.load(lib_key) if exact and not symbolic else None
    c = _from_library(sc, entry, lib_key) if entry is not None else None
    if c is None:
        c = _from_symbols(sc)
        if exact and not symbolic:
            compiled.build_in_background(lib_key, sc)
    _CACHE[key] = c
    return c, False


def _from_symbols(sc: Scenario) -> Compiled:
    form = build(sc)
    t0 = time.perf_counter()
    x, g, f = form.prob.xvec(), form.prob.gvec(), form.prob.objective()
    progress = IterationProgress(form.prob.n_x, form.prob.n_g)
    g_fn = ca.Function("g", [x], [g])
    mx = MXProblem(form.prob.n_x, ca.Function("f", [x], [f]), g_fn)
    opts = {**ipopt_options(sc, False), "iteration_callback": progress}
    if sc.solver.hessian == "exact":  # differentiated here, per piece (planner/derivatives.py)
        derivs = nlp_derivatives(form.prob)
        solver = None  # built on first use (solver_for): a warm start from the memory needs only its own
    else:  # limited-memory Hessian: nlpsol differentiates the SX expressions for the gradient and Jacobian
        derivs = {}
        solver = _nlpsol("spacecrawl", {"x": x, "f": f, "g": g}, opts)
    names, outs = pack_outputs(form)
    pack = ca.Function("pack", [x], outs)
    lift_fn = form.prob.lifted_function()
    return Compiled(form, solver, pack, names, g_fn, time.perf_counter() - t0, derivs, "built", lift_fn, progress, mx)


def _from_library(sc: Scenario, e: compiled.Entry, lib_key: str) -> Compiled | None:
    """The structure from its compiled library: the variables laid out for sc (no symbolic
    problem), the numbers of the rest from the entry; None when they do not match (then removed)."""
    form = build(sc, layout_only=True)
    t0 = time.perf_counter()
    prob = form.prob
    try:
        compiled.restore(prob, e)
    except ValueError as err:
        print(f"note: compiled structure {lib_key} does not match this problem ({err}); ignored", file=sys.stderr)
        compiled.remove(lib_key)
        return None
    fns = e.functions
    if prob.lifted:  # a consistent initial guess of the lifted samples, as a symbolic build makes
        first = prob.blocks[prob.lifted[0][0]].offset
        vals = np.array(fns["lift"](np.concatenate(prob.x0))).ravel()
        sizes = [int(np.prod(prob.blocks[name].shape)) for name, _ in prob.lifted]
        prob.x0[-len(sizes):] = np.split(vals, np.cumsum(sizes)[:-1])
        assert first + len(vals) == prob.n_x
    progress = IterationProgress(prob.n_x, prob.n_g)
    mx = MXProblem(prob.n_x, fns["f"], fns["g"])
    derivs = {"grad_f": fns["nlp_grad_f"], "jac_g": fns["nlp_jac_g"], "hess_lag": fns["nlp_hess_l"]}
    return Compiled(form, None, fns["pack"], e.pack_names, fns["g"], time.perf_counter() - t0, derivs, "compiled",
                    fns["lift"], progress, mx, row_times=fns["row_times"])


def arrays_for(comp: Compiled, sc: Scenario) -> dict[str, np.ndarray]:
    """Bounds and initial guess of sc on the compiled structure. A new start or goal pose only
    re-lays the variables out numerically (formulation.build(layout_only=True)) and refills the
    lifted samples from the compiled lift function: no symbolic rebuild, no new solver."""
    arr = comp.form.prob.arrays()
    if not _poses_differ(comp.form.scenario, sc):
        return arr
    lay = build(sc, layout_only=True).prob.arrays()
    n = len(lay["x0"])
    first_lifted = min((comp.form.prob.blocks[name].offset for name, _ in comp.form.prob.lifted), default=n)
    assert first_lifted == n, "lifted blocks must follow every other variable (formulation.build)"
    for k in ("x0", "lbx", "ubx"):  # the lifted blocks come last; their bounds are free
        arr[k][:n] = lay[k]
    arr["x0"][n:] = np.array(comp.lift_fn(arr["x0"])).ravel()
    return arr


def solver_for(comp: Compiled, warm: bool, mu_init: float = WARM_MU, max_iter: int | None = None) -> Any:
    """The cold solver, or a warm-start one (IPOPT's warm-start options at this mu_init, and at
    most max_iter iterations if given) built on the same derivative functions, so that every solve
    of a structure differentiates it once."""
    if not warm:
        if comp.solver is None:  # exact Hessian: on the shared derivative functions
            opts = {**ipopt_options(comp.form.scenario, False), "iteration_callback": comp.progress}
            comp.solver = comp.mx.solver("spacecrawl", {**opts, **comp.derivatives})
        return comp.solver
    key = (mu_init, max_iter)
    if key not in comp.warm_solvers:
        form = comp.form
        opts = {**ipopt_options(form.scenario, True, mu_init), "iteration_callback": comp.progress}
        if max_iter is not None:
            opts["ipopt.max_iter"] = max_iter
        name = f"spacecrawl_warm_{len(comp.warm_solvers)}"
        if comp.derivatives:
            comp.warm_solvers[key] = comp.mx.solver(name, {**opts, **comp.derivatives})
        else:  # limited-memory Hessian: no derivative functions to share
            comp.warm_solvers[key] = _nlpsol(name, {"x": form.prob.xvec(), "f": form.prob.objective(),
                                                    "g": form.prob.gvec()}, opts)
    return comp.warm_solvers[key]


def switch_blocks(form: Formulation) -> list[str]:
    """Names of the switch-time variable blocks (one per arm and one for the thrust segments)."""
    return [n for n in form.prob.blocks if n.endswith(".switch")]


def solve(sc: Scenario, warm: Result | None = None, staged: bool = True, progress: bool = False,
          memory: bool = True) -> Result:
    """Plan `sc`. From the plan memory (planner/memory.py) when it holds a solution of sc's
    structure within MEMORY_MAX_DISTANCE: a warm start with the neighbour's switch times held,
    then (beyond POLISH_DISTANCE) a free-timing polish; if that fails, the cold solve runs.
    Cold, with free switch times, the solve is staged: first with the durations fixed at the
    initial-guess gait (IPOPT converges in ~20 iterations), then with the durations free,
    warm-started from it (optimizing both at once from the cold guess measured 31-366
    iterations). If stage 2 fails, stage 1's plan is returned (feasible for the full problem too:
    its durations lie inside the windows) and the summary says so. Every solved plan is
    remembered unless memory=False (`plan --cold`: neither read nor written). progress shows a
    line per stage on stderr (planner/progress.py)."""
    if warm is None and memory:
        r = _solve_from_memory(sc, progress)
        if r is not None:
            _remember(sc, r)
            return r
    r = _solve_cold(sc, warm, staged, progress)
    if memory and warm is None and r.success:
        _remember(sc, r)
    return r


def _memory_digest(sc: Scenario) -> tuple[str, Compiled, bool]:
    comp, cached = compile_problem(sc)
    return memory.structure_digest(structure_key(sc), comp.form.parts.model), comp, cached


def _remember(sc: Scenario, r: Result) -> None:
    digest, _, _ = _memory_digest(sc)
    memory.remember(digest, sc, r.x, r.lam_x, r.lam_g, r.cost)


def _solve_from_memory(sc: Scenario, progress: bool) -> Result | None:
    """The warm path of `solve`, or None (no neighbour near enough, or its warm solve failed)."""
    if not memory.memory_dirs():
        return None
    digest, comp, cached = _memory_digest(sc)
    hit = memory.nearest(digest, sc, comp.form.prob.n_x, comp.form.prob.n_g)
    if hit is None or hit[1] > MEMORY_MAX_DISTANCE:
        return None
    entry, dist = hit
    start = SimpleNamespace(x=retarget(entry.x, entry.poses, comp, sc), lam_x=entry.lam_x, lam_g=entry.lam_g)
    r1 = _solve_once(sc, start, fixed_timing=True, progress=progress, label=f"{sc.name} (from memory, timing held)",
                     mu_init=MEMORY_MU, max_iter=MEMORY_HELD_MAX_ITER)
    if not r1.success:
        print(f"note: the warm start from {entry.scenario} ({entry.path.name}) failed ({r1.status}); solving cold",
              file=sys.stderr)
        return None
    if not cached:  # the structure was built here, before the memory could be looked up
        r1.build_s += comp.form.build_s
        r1.setup_s += comp.setup_s
    stages = [("held (from memory)", r1)]
    if _free_timing(sc) and dist > POLISH_DISTANCE:
        r2 = _solve_once(sc, r1, progress=progress, label=f"{sc.name} (from memory, timing free)", mu_init=MEMORY_MU)
        if r2.success:
            stages.append(("free (polish)", r2))
    best = stages[-1][1]
    _combine(best, stages)
    best.plan.summary.update({"warm_start_from": entry.scenario, "warm_start_entry": entry.path.name,
                              "warm_start_distance": dist, "durations_optimized": len(stages) > 1})
    return best


def _free_timing(sc: Scenario) -> bool:
    """Whether any switch time of sc may move (gait or thrust segments)."""
    return sc.gait.window > 0 or (sc.thrusters.enabled and sc.thrusters.window > 0)


def _combine(best: Result, stages: list[tuple[str, Result]]) -> None:
    """Sum the stages' times and iterations into `best` and record each stage in its summary."""
    runs = [r for _, r in stages]
    stage_rows = [{"durations": what, "status": r.status, "iterations": r.iterations, "solve_time_s": r.solve_s,
                   "cost": r.cost} for what, r in stages]
    best.solve_s = sum(r.solve_s for r in runs)
    best.iterations = sum(r.iterations for r in runs)
    best.build_s, best.setup_s = sum(r.build_s for r in runs), sum(r.setup_s for r in runs)
    best.timings = {k: sum(r.timings.get(k, 0) for r in runs) for k in set().union(*(r.timings for r in runs))}
    best.plan.summary.update({
        "solve_time_s": best.solve_s, "iterations": best.iterations, "build_time_s": best.build_s,
        "setup_time_s": best.setup_s, "solver_source": runs[0].plan.summary["solver_source"],
        "stages": stage_rows})


def _solve_cold(sc: Scenario, warm: Result | None, staged: bool, progress: bool) -> Result:
    if warm is not None or not staged or not _free_timing(sc):
        return _solve_once(sc, warm, progress=progress)
    r1 = _solve_once(sc, fixed_timing=True, progress=progress, label=f"{sc.name} (durations fixed)")
    if not r1.success:
        return r1
    r2 = _solve_once(sc, r1, progress=progress, label=f"{sc.name} (durations free)")
    best = r2 if r2.success else r1
    _combine(best, [("fixed", r1), ("free (warm start)", r2)])
    best.plan.summary["durations_optimized"] = r2.success
    best.plan.summary["scenario"] = sc.name
    return best


def _solve_once(sc: Scenario, warm: Any = None, fixed_timing: bool = False, progress: bool = False,
                label: str | None = None, mu_init: float = WARM_MU, max_iter: int | None = None) -> Result:
    """One IPOPT call. fixed_timing holds every switch time at its initial guess, or at the warm
    start's (by its bounds: the same compiled problem serves every stage). warm: a Result, or
    anything with x, lam_x and lam_g (a remembered solution)."""
    try:  # IPOPT checks its options where a solver is built: here, or for the warm solver below
        comp, cached = compile_problem(sc)
        build_s, setup_s = (0.0, 0.0) if cached else (comp.form.build_s, comp.setup_s)
        form = comp.form
        t0 = time.perf_counter()
        arr = arrays_for(comp, sc)
        if cached:
            build_s = time.perf_counter() - t0
        if fixed_timing:
            held = arr["x0"] if warm is None else np.asarray(warm.x, float)
            for name in switch_blocks(form):
                b = form.prob.blocks[name]
                sl = slice(b.offset, b.offset + int(np.prod(b.shape)))
                arr["lbx"][sl] = arr["ubx"][sl] = held[sl]
        args = dict(x0=arr["x0"], lbx=arr["lbx"], ubx=arr["ubx"], lbg=arr["lbg"], ubg=arr["ubg"])
        if warm is not None:
            args.update(x0=warm.x, lam_x0=warm.lam_x, lam_g0=warm.lam_g)
        if (comp.solver is None if warm is None else (mu_init, max_iter) not in comp.warm_solvers):
            t0 = time.perf_counter()  # this solve's solver is built now: set-up, not solve time
            solver_for(comp, warm is not None, mu_init, max_iter)
            setup_s += time.perf_counter() - t0
        solver = solver_for(comp, warm is not None, mu_init, max_iter)
    except OptionsRejected as e:
        raise rejected_options(sc, str(e)) from None
    comp.progress.start(label or sc.name, arr["lbg"], arr["ubg"], progress)
    t0 = time.perf_counter()
    try:
        with heap.kept():
            sol = solver(**args)
    except RuntimeError as e:  # IPOPT / CasADi evaluation errors: one line, not a traceback
        raise SpacecrawlError(f"IPOPT could not run on {sc.name}: {str(e).strip().splitlines()[-1]}") from None
    finally:
        comp.progress.finish()
    solve_s = time.perf_counter() - t0
    st = solver.stats()
    if st.get("return_status") == "Invalid_Option":  # e.g. an HSL solver whose library did not load
        raise rejected_options(sc, "it could not set up the linear solver")
    x = np.array(sol["x"]).ravel()
    g = np.array(comp.g_fn(x)).ravel()
    viol = np.maximum(np.maximum(arr["lbg"] - g, g - arr["ubg"]), 0.0)
    vx = np.maximum(np.maximum(arr["lbx"] - x, x - arr["ubx"]), 0.0)
    worst = "none"
    mv = float(max(viol.max(initial=0.0), vx.max(initial=0.0)))
    if viol.size and viol.max() > 0:
        fam, row = form.prob.row_family(int(np.argmax(viol)))
        worst = f"{fam}[{row}] ({viol.max():.3g})"
    timings = {k[7:]: float(v) for k, v in st.items() if k.startswith("t_wall_") and isinstance(v, float)}
    timings.update({f"n_call_{k[7:]}": int(v) for k, v in st.items() if k.startswith("n_call_")})
    status = "solved" if st.get("success") else str(st.get("return_status"))
    plan = sample_plan(form, comp, x)
    err = float(np.linalg.norm(plan.base_pos[-1] - np.array(sc.goal_pos)))
    f_norm = np.linalg.norm(plan.ee_force, axis=-1)
    acc = np.linalg.norm(plan.base_acc, axis=-1)
    plan.summary = {"scenario": sc.name, "status": status, "solve_time_s": solve_s,
                    "iterations": int(st.get("iter_count", -1)), "cost": float(sol["f"]),
                    "max_constraint_violation": mv, "thrusters": sc.thrusters.enabled,
                    "final_base_pos_error_m": err, "peak_contact_force_N": float(f_norm.max()),
                    "rms_base_acc": float(np.sqrt(np.mean(acc ** 2))),
                    "peak_base_acc": float(acc.max()),
                    "rms_base_acc_xyz": np.sqrt(np.mean(plan.base_acc ** 2, 0)).tolist(),
                    # smoothness (paper Fig. 6b: thrusters make the body's motion smoother)
                    "rms_base_jerk_xyz": np.sqrt(np.mean(np.gradient(plan.base_acc, plan.t, axis=0) ** 2, 0)).tolist(),
                    "rms_base_angular_acc": float(np.sqrt(np.mean(np.sum(
                        np.gradient(plan.base_omega, plan.t, axis=0) ** 2, 1)))),
                    "max_abs_base_euler_deg": np.degrees(np.abs(plan.base_euler).max(0)).tolist(),
                    "worst_constraint": worst, "build_time_s": build_s, "setup_time_s": setup_s,
                    "solver_source": comp.source, "setup_reused": cached,
                    "variables": form.prob.n_x, "constraints": form.prob.n_g,
                    "polys_per_phase": sc.gait.polys_per_phase, "contacts": sc.gait.contacts,
                    "duration_s": sc.duration, "goal_base_pos": list(sc.goal_pos), "scenario_source": sc.source,
                    "clearance_m": sc.clearance, "gait_origin": "initial guess: crawl in gait.order, one arm "
                    "swinging at a time (kept by the gait_order constraint); switch times optimized "
                    "within +-gait.window", "durations_optimized": bool(sc.gait.window > 0)}
    lam_x, lam_g = np.array(sol["lam_x"]).ravel(), np.array(sol["lam_g"]).ravel()
    plan.solution = {"x": x, "lam_x": lam_x, "lam_g": lam_g}  # where a replan starts from (planner/replan.py)
    return Result(plan, status, bool(st.get("success")), int(st.get("iter_count", -1)), float(sol["f"]), mv, worst,
                  solve_s, build_s, setup_s, timings, x, lam_x, lam_g, form.prob.n_x, form.prob.n_g, form)


def _poses_differ(a: Scenario, b: Scenario) -> bool:
    def numbers(s: Scenario) -> tuple:
        return s.start_pos, s.start_euler, s.goal_pos, s.goal_euler, s.start_vel, s.start_euler_rate
    return numbers(a) != numbers(b)


def sample_plan(form: Formulation, comp: Compiled, x: np.ndarray) -> Plan:
    """The solution sampled at 100 Hz into the plan-file arrays."""
    sc, parts = form.scenario, form.parts
    vals = {n: np.array(v) for n, v in zip(comp.pack_names, comp.pack(x))}
    T = sc.duration
    t = np.linspace(0.0, T, int(round(T * SAMPLE_HZ)) + 1)
    sp = lambda name, d=0: eval_packed(vals[f"spline/{name}"], t, d)  # noqa: E731
    pos, vel, acc = sp("base_pos"), sp("base_pos", 1), sp("base_pos", 2)
    eul, eul_d = sp("base_euler"), sp("base_euler", 1)
    omega, _ = omega_np(eul, eul_d)
    u = sp("thrust")
    if not sc.thrusters.enabled:
        u = np.zeros_like(u)
    thr = np.stack([np.maximum(u[:, 0], 0), np.maximum(-u[:, 0], 0), np.maximum(u[:, 1], 0),
                    np.maximum(-u[:, 1], 0), np.maximum(u[:, 2], 0), np.maximum(-u[:, 2], 0)], -1)
    ee_pos, ee_f, contact = [], [], []
    switch, phase_contact = {}, {}
    for arm in parts.arms:
        a = arm.arm
        ee_pos.append(sp(f"ee.{a}.pos"))
        sw = vals[f"switch/{a}"].ravel()
        flags = np.array(arm.timeline.contact)
        ph = np.clip(np.searchsorted(sw, t, side="right") - 1, 0, len(flags) - 1)
        c = flags[ph]
        f = sp(f"ee.{a}.force") * c[:, None]  # exactly zero in swing
        ee_f.append(f)
        contact.append(c)
        switch[a], phase_contact[a] = sw, flags
    switch["thrust"] = vals["switch/thrust"].ravel()
    splines = {k[7:]: v for k, v in vals.items() if k.startswith("spline/")}
    return Plan(t=t, base_pos=pos, base_euler=eul, base_vel=vel, base_acc=acc, base_omega=omega, thrust_body=u,
                thrusters=thr, ee_pos=np.stack(ee_pos, 1), ee_force=np.stack(ee_f, 1),
                contact=np.stack(contact, 1), arm_names=tuple(parts.model.arm_names), robot=sc.robot,
                surface=sc.surface_table, splines=splines, switch=switch, phase_contact=phase_contact)
