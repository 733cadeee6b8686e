"""`spacecrawl plan`, `spacecrawl check` and `spacecrawl study` (the planner's sub-commands)."""

from __future__ import annotations

import json
import os

from spacecrawl.errors import SpacecrawlError


def register(sub) -> None:
    # IPOPT's linear algebra on one thread, as the benchmark measures it (the planner is
    # latency-bound on a shared 2-core machine). Set before CasADi is first loaded.
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    p = sub.add_parser("plan", help="plan a scenario by trajectory optimization (paper §3)",
                       description="Solve SCENARIO (a built-in name: case1-x, case1-xy, case2-approach; or a "
                                   ".toml path) with IPOPT, showing its progress on one line, and write "
                                   "DIR/plan.npz, DIR/plan.json and figures. A plan near a remembered one starts "
                                   "from it (the plan memory, planner/memory.py, in SPACECRAWL_CACHE_DIR or the "
                                   "user's cache folder; SPACECRAWL_CACHE_DIR=off turns it off); with "
                                   "SPACECRAWL_CACHE_DIR=DIR the solver's derivatives are kept on disk too.")
    p.add_argument("scenario")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--no-thrusters", action="store_true", help="plan without thrusters (paper's previous work)")
    p.add_argument("--compare", action="store_true",
                   help="also plan the same scenario with thrusters off and overlay both in the figures")
    p.add_argument("--polys-per-phase", type=int, help="cubic pieces per swing / contact phase (2..5)")
    p.add_argument("--contacts", type=int, help="contact phases per arm")
    p.add_argument("--verbose", action="store_true", help="show IPOPT's own iteration log")
    p.add_argument("--quiet", action="store_true", help="no progress line, only the summary")
    p.add_argument("--cold", action="store_true",
                   help="solve from the crawl guess, ignoring the plan memory (and not adding to it)")
    p.add_argument("--no-plots", action="store_true", help="write the plan without figures")
    p.set_defaults(func=cmd_plan, renders=False)

    c = sub.add_parser("check", help="check a plan's physics from its sampled arrays",
                       description="Re-derive dynamics residual, contact, clearance, box and thruster checks "
                                   "from PLAN_DIR/plan.npz; exit 1 when any check fails.")
    c.add_argument("plan_dir")
    c.set_defaults(func=cmd_check, renders=False)

    s = sub.add_parser("study", help="planning studies: polys (2,3,4,5 per phase) or contacts (4 vs 6)",
                       description="Run one of the paper's planning studies on SCENARIO and write each plan, "
                                   "DIR/study_KIND.png and DIR/study_KIND.json.")
    s.add_argument("kind", choices=("polys", "contacts"))
    s.add_argument("scenario", nargs="?", default="case1-x")
    s.add_argument("--out", required=True)
    s.add_argument("--no-thrusters", action="store_true")
    s.add_argument("--verbose", action="store_true", help="show IPOPT's iteration log")
    s.set_defaults(func=cmd_study, renders=False)


def _scenario(args, thrusters: bool | None = None):
    from spacecrawl.planner.scenario import load_scenario

    sc = load_scenario(args.scenario)
    on = thrusters if thrusters is not None else (None if not getattr(args, "no_thrusters", False) else False)
    return sc.with_changes(thrusters=on, polys_per_phase=getattr(args, "polys_per_phase", None),
                           contacts=getattr(args, "contacts", None))


def cmd_plan(args) -> int:
    from spacecrawl.plan.file import save_plan
    from spacecrawl.paths import prepare_out_dir
    from spacecrawl.planner.formulation import robot_model, validate
    from spacecrawl.planner.solve import solve

    sc = _scenario(args)
    validate(sc, robot_model(sc.robot))  # an impossible scenario fails before anything is written
    out = prepare_out_dir(args.out)  # and a bad --out before the solve
    if not args.verbose:
        sc = sc.with_changes(print_level=0)
    progress = not args.quiet and not args.verbose
    r = solve(sc, progress=progress, memory=not args.cold)
    save_plan(r.plan, out)
    plans = {"thrusters on" if sc.thrusters.enabled else "thrusters off": r.plan}
    if args.compare and sc.thrusters.enabled:
        r_off = solve(sc.with_changes(thrusters=False), progress=progress, memory=not args.cold)
        save_plan(r_off.plan, out / "no_thrusters")
        plans["thrusters off"] = r_off.plan
        print(f"thrusters off: status {r_off.status}, peak contact force {r_off.plan.summary['peak_contact_force_N']:.3g} N, "
              f"rms body acc {r_off.plan.summary['rms_base_acc']:.3g} m/s^2")
    if not args.no_plots:
        from spacecrawl.planner.plots import plan_figures

        plan_figures(plans, out)
    s = r.plan.summary
    print(f"{sc.name}: {r.status} in {r.iterations} iterations, IPOPT {r.solve_s:.2f} s "
          f"(build {r.build_s:.2f} s, solver set-up {r.setup_s:.2f} s), {r.n_x} variables, {r.n_g} constraints")
    print(f"  cost {r.cost:.5g}, max violation {r.max_violation:.2e}, final position error "
          f"{s['final_base_pos_error_m']:.2e} m, peak contact force {s['peak_contact_force_N']:.3g} N, "
          f"rms body acc {s['rms_base_acc']:.3g} m/s^2")
    if "warm_start_from" in s:
        print(f"  warm start from the remembered {s['warm_start_from']} (distance {s['warm_start_distance']:.3f}), "
              + ", ".join(f"{st['durations']} {st['iterations']} it" for st in s["stages"]))
    print(f"  wrote {out / 'plan.npz'}, {out / 'plan.json'}" + ("" if args.no_plots else " and figures"))
    if not r.success:
        raise SpacecrawlError(f"IPOPT failed on {sc.name}: status {r.status}; worst violated constraint {r.worst} "
                              f"(plan written to {out} for inspection)")
    return 0


def cmd_check(args) -> int:
    from spacecrawl.planner.checker import check_plan
    from spacecrawl.planner.formulation import robot_model
    from spacecrawl.plan.file import load_plan

    plan = load_plan(args.plan_dir)
    rep = check_plan(plan, robot_model(plan.robot))
    print(rep.text())
    return 0 if rep.passed else 1


def cmd_study(args) -> int:
    from spacecrawl.paths import prepare_out_dir
    from spacecrawl.planner.studies import run_study

    prepare_out_dir(args.out)
    sc = _scenario(args)
    if not args.verbose:
        sc = sc.with_changes(print_level=0)
    rows = run_study(args.kind, sc, args.out)
    print(json.dumps(rows))
    return 0 if all(r["status"] == "solved" for r in rows) else 1
