"""`spacecrawl track PLAN_DIR --controller NAME [--seed S] [--randomize] --out DIR`."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from spacecrawl.errors import SpacecrawlError
from spacecrawl.evaluate.controllers import names_help, policy_controllers
from spacecrawl.executor import add_cluster_option

if TYPE_CHECKING:
    from spacecrawl.evaluate.runner import TrackingResult

VIDEO_FPS = 25.0  # frames per second of track --video
MAX_REPLAN_HZ = 10.0  # a replan starts at a body-spline knot (every 0.1 s by default)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("track", help="track a plan in the full-dynamics simulator under a controller",
                       description="Play PLAN_DIR at the policy rate in the simulator under a controller and "
                                   "write tracking.json, tracking.npz and figures to --out.")
    p.add_argument("plan_dir", metavar="PLAN_DIR", help="directory written by `spacecrawl plan`")
    # not `choices=`: controllers registered later (the learned policy) must be accepted, and an
    # unknown name must give the project's one-line error
    p.add_argument("--controller", default="diffik", help=f"controller name ({names_help()})")
    p.add_argument("--policy", default=None,
                   help=f"exported policy (file or directory) for --controller {', '.join(policy_controllers())} "
                        "(default: the shipped one)")
    p.add_argument("--seed", type=int, default=0, help="seed of the run's random draws (default 0)")
    p.add_argument("--randomize", action="store_true",
                   help="apply the paper's Appendix A.3 randomization and observation noise (off by default)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.add_argument("--video", action="store_true",
                   help="also render the run to DIR/tracking.mp4 (25 fps, the plan's body path and EE targets drawn)")
    p.add_argument("--force", action="store_true",
                   help="track a plan that plan.json marks failed, or whose arrays stop before its duration")
    p.add_argument("--events", default=None, metavar="FILE",
                   help="goal changes and keep-out zones during the run, a TOML file (evaluate/events.py has an "
                        "example); a dock inside an active keep-out or a final body position more than 5 cm from "
                        "the goal in force loses the run")
    _replan_arguments(p)
    _view_arguments(p)
    p.set_defaults(func=run)

    f = sub.add_parser("faults", help="track a plan once per fault of the catalog and say which are survived",
                       description="Run PLAN_DIR under each fault of the catalog (evaluate/faults.py) and "
                                   "write DIR/faults.json and DIR/faults.md.",
                       epilog=_FaultCatalogHelp.CATALOG, formatter_class=_FaultCatalogHelp)
    f.add_argument("plan_dir", metavar="PLAN_DIR")
    f.add_argument("--controller", default="impedance", help=f"controller name ({names_help()})")
    f.add_argument("--policy", default=None, help=f"exported policy for --controller {', '.join(policy_controllers())}")
    f.add_argument("--catalog", default="faults", choices=("faults", "changes"),
                   help="faults (the default): disturbances of the robot; changes: of its environment (a new "
                        "goal, a keep-out zone) and disturbances where replanning must do no harm")
    f.add_argument("--faults", nargs="+", default=None, help="a subset of the catalog (default: all)")
    f.add_argument("--out", required=True, help="output directory")
    f.add_argument("--seed", type=int, default=0, help="seed of the runs' random draws (noise faults; default 0)")
    _replan_arguments(f)
    _view_arguments(f)
    f.set_defaults(func=_faults)

    v = sub.add_parser("validate", help="score policies against impedance and their base on library plans",
                       description="Track every plan of a (held-out) library with each policy, its base and "
                                   "impedance; print one JSON line per policy (evaluate/validate.py).")
    v.add_argument("policies", nargs="+", metavar="POLICY", help="exported policies (files or directories)")
    v.add_argument("--library", default="out/library_val", help="plan library directory (default out/library_val)")
    v.add_argument("--plans", type=int, default=16, help="how many of its plans (default 16)")
    v.add_argument("--out", type=Path, help="also append the JSON lines to this file")
    v.add_argument("--cache", type=Path, help="keep the baselines' errors in this JSON file between calls")
    v.add_argument("--jobs", type=int, default=1,
                   help="tracking runs at once, one process (core) each (default 1: beside a training)")
    add_cluster_option(v)
    v.add_argument("--plot", type=Path, metavar="PNG",
                   help="draw the held-out learning curves (rl / rl-base against samples, per run) of every "
                        "line in --out, or of this call's policies without --out")
    v.set_defaults(func=_validate, renders=False)


class _FaultCatalogHelp(argparse.HelpFormatter):
    """Shows the fault catalog (evaluate/faults.py FAULTS) as the epilog. It is read when help is
    printed, not when the CLI is built: the catalog imports torch."""

    CATALOG = "\0fault catalog\0"

    def add_text(self, text: str | None) -> None:
        if text == self.CATALOG:
            from spacecrawl.evaluate.faults import CATALOGS

            for catalog, entries in CATALOGS.items():
                super().add_text(f"--catalog {catalog}:")
                for name, cls in entries.items():
                    super().add_text(f"  {name}: {cls.description}")
            return
        super().add_text(text)


def _view_arguments(p: argparse.ArgumentParser) -> None:
    """--view: cli.py opens `spacecrawl view` on --out once the command has written it."""
    p.add_argument("--view", action="store_true", help="open the run in the browser viewer when it ends (`spacecrawl view`)")
    p.add_argument("--port", type=int, default=8080, help="the viewer's port with --view (default 8080)")


def _replan_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--replan", type=float, default=None, metavar="HZ",
                   help="check the robot against its plan HZ times a second and re-solve the rest of the maneuver "
                        "from the observed state when it is off the plan (evaluate/replanning.py; the solve's "
                        "wall time is simulated as latency)")
    p.add_argument("--replan-always", action="store_true",
                   help="with --replan: re-solve at every check, even on the plan (no dead band)")
    p.add_argument("--replan-latency", type=float, default=None, metavar="S",
                   help="with --replan: each replan takes effect S seconds after its check, whatever its "
                        "solve took (default: the solve's wall time, so results depend on the machine's load)")


def _check_replan(args: argparse.Namespace) -> None:
    """The --replan flags' one-line errors, before anything is read or written."""
    if args.replan is None and args.replan_always:
        raise SpacecrawlError("--replan-always needs --replan HZ")
    latency = args.replan_latency
    if latency is not None and (args.replan is None or not np.isfinite(latency) or latency < 0):
        raise SpacecrawlError(f"--replan-latency needs --replan HZ and a number of seconds >= 0 (got {latency:g})")
    if args.replan is not None and (not np.isfinite(args.replan) or not 0 < args.replan <= MAX_REPLAN_HZ):
        raise SpacecrawlError(f"--replan must be a rate in (0, {MAX_REPLAN_HZ:g}] Hz (got {args.replan:g}); "
                              f"a replan starts at a body knot, every 0.1 s at most")


def _replanner(args: argparse.Namespace):
    """(replanner, trigger) for --replan, or (None, None)."""
    if args.replan is None:
        return None, None
    from spacecrawl.evaluate.replanning import ReplanTrigger
    from spacecrawl.plan import file as plan_io
    from spacecrawl.planner.replan import replanner_for

    plan = plan_io.load_plan(args.plan_dir)
    if not plan.solution:
        print(f"{args.plan_dir} stores no solver state (written before replanning existed): solving "
              f"{plan.summary.get('scenario', 'its scenario')} again to replan from it")
    return replanner_for(plan, progress=True), ReplanTrigger(always=args.replan_always, latency_s=args.replan_latency)


def _replan_line(summary: dict) -> str:
    r = summary["replanning"]
    med = "-" if r["solve_time_median_s"] is None else f"{r['solve_time_median_s']:.2f} s"
    return (f"replanning at {r['rate_hz']:g} Hz: {r['count']} replans in {r['checks']} checks, {r['failures']} failed "
            f"(last good plan kept), median solve {med}, {r['late']} longer than the period")


def _faults(args: argparse.Namespace) -> int:
    from spacecrawl.evaluate import fault_catalog
    from spacecrawl.evaluate.controllers import make_controller
    from spacecrawl.evaluate.faults import CATALOGS, make_fault
    from spacecrawl.paths import prepare_out_dir
    from spacecrawl.plan.track import load_track_plan

    _check_replan(args)
    names = args.faults or list(CATALOGS[args.catalog])
    for name in names:
        make_fault(name)  # an unknown name fails before any run
    plan = load_track_plan(args.plan_dir)
    if plan.not_trackable:
        raise SpacecrawlError(f"not running faults on {args.plan_dir}: {plan.not_trackable}")
    options = {"policy": args.policy} if args.policy else {}
    make_controller(args.controller, **options)  # unknown names and missing policies fail before any run
    out = prepare_out_dir(args.out)
    replanner, trigger = _replanner(args)

    def show(row: dict) -> None:
        goal = (f", to the goal in force {row['final_goal_error_m']:.3f} m, {row['keepout_docks']} keep-out docks"
                if "final_goal_error_m" in row else "")
        print(f"  {row['name']:15s} {'survived' if row['survived'] else 'FAILED  '}  final body error "
              f"{row['final_base_error_m']:.3f} m{goal}, break-aways {row['dock_breakaways']} "
              f"({row['unrecovered_breakaways']} unrecovered), peak dock force {row['peak_dock_force_N']:.0f} N"
              + (f", {row['replans']} replans ({row['replan_failures']} failed)" if "replans" in row else ""),
              flush=True)

    how = f", replanning at {args.replan:g} Hz" if replanner is not None else ""
    print(f"faults on {plan.name} with {args.controller}{how} ({len(names)} faults and a fault-free run)")
    plan_dir = str(Path(args.plan_dir).resolve())

    def keep(name: str, res) -> None:  # each run's series, for `spacecrawl view`
        res.summary["plan_dir"] = plan_dir
        save_result(res, out / name, plots=False)

    rows = fault_catalog.run_catalog(plan, args.controller, names, options, on_row=show, replanner=replanner,
                                     replan_hz=args.replan or 0.0, trigger=trigger, on_run=keep, seed=args.seed)
    fault_catalog.write(out, rows, args.controller, plan.name, replan_hz=args.replan, plan_dir=plan_dir,
                        seed=args.seed)
    n_ok = sum(r["survived"] for r in rows if r["name"] != "none")
    print(f"survived {n_ok} of {len(rows) - 1}; wrote {out}/faults.json, faults.md and each run's tracking.npz")
    return 0


def _validate(args: argparse.Namespace) -> int:
    from spacecrawl.evaluate.validate import validate_many
    from spacecrawl.executor import cli_cluster

    if args.plans < 1:
        raise SpacecrawlError(f"--plans must be >= 1 (got {args.plans})")
    if args.plot is not None and not args.plot.parent.resolve().is_dir():  # before the long validation
        raise SpacecrawlError(f"--plot {args.plot}: directory {args.plot.parent} does not exist")
    results: list[dict] = []

    def emit(res: dict) -> None:
        results.append(res)
        line = json.dumps(res)
        print(line, flush=True)
        if args.out is not None:
            with open(args.out, "a") as f:
                f.write(line + "\n")

    validate_many(args.policies, args.library, args.plans, on_result=emit, cache=args.cache, jobs=args.jobs,
                  cluster=cli_cluster(args.cluster))
    if args.plot is not None:
        from spacecrawl.evaluate.plots import plot_validation

        rows = [json.loads(ln) for ln in args.out.read_text().splitlines() if ln.strip()] if args.out else results
        print(f"wrote {plot_validation(rows, args.plot)}")
    return 0


def run(args: argparse.Namespace) -> int:
    from spacecrawl.evaluate.controllers import make_controller
    from spacecrawl.evaluate.events import load_events
    from spacecrawl.evaluate.runner import run_tracking
    from spacecrawl.plan.track import load_track_plan

    _check_replan(args)
    events = load_events(args.events) if args.events is not None else None  # a bad file fails first
    options = {}
    if args.policy is not None:
        options["policy"] = args.policy  # make_controller refuses it for a controller without one
    from spacecrawl.paths import prepare_out_dir

    plan = load_track_plan(args.plan_dir)  # a malformed plan file fails first, in one line
    if plan.not_trackable and not args.force:
        raise SpacecrawlError(f"not tracking {args.plan_dir}: {plan.not_trackable}; --force tracks it anyway")
    ctrl = make_controller(args.controller, **options)  # unknown names and missing policies fail next
    if events is not None:
        events.keepout_discs(plan)  # a keep-out on an unknown arm, or one with no touchdown left, fails here
    out = prepare_out_dir(args.out)
    replanner, trigger = _replanner(args)
    if plan.not_trackable:
        print(f"warning: tracking anyway (--force): {plan.not_trackable}")
    print(f"tracking {plan.name} ({plan.robot.name}, {plan.t[-1]:.1f} s) with {args.controller}"
          f"{' (randomized)' if args.randomize else ''}, seed {args.seed}")
    res = run_tracking(plan, ctrl, seed=args.seed, randomize=args.randomize, replanner=replanner,
                       replan_hz=args.replan or 0.0, replan_trigger=trigger, events=events)
    res.summary["plan_dir"] = str(Path(args.plan_dir).resolve())  # what `spacecrawl view` shows beside the run
    save_result(res, out, plots=not args.no_plots)
    if args.video:
        import time

        from spacecrawl.robot.model_builder import build_model
        from spacecrawl.robot.render import PATH_EVERY_S, render_video

        stride = max(1, int(round(plan.robot.policy_hz / VIDEO_FPS)))
        qpos = res.series["qpos"][::stride]
        ok = np.all(np.isfinite(qpos), axis=1)
        t = (np.arange(len(res.series["qpos"])) / plan.robot.policy_hz)[::stride][ok]
        # the targets in force (under --replan, each replan's from its switch on)
        ts, body_plan, ee_plan = res.series["t"], res.series["planned_base_pos"], res.series["planned_ee_pos"]
        body = np.stack([np.interp(t, ts, body_plan[:, i]) for i in range(3)], -1)
        ee = np.stack([np.stack([np.interp(t, ts, ee_plan[:, a, i]) for i in range(3)], -1)
                       for a in range(ee_plan.shape[1])], 1)
        every = max(1, int(round(PATH_EVERY_S * plan.robot.policy_hz)))
        on_ground = lambda p: np.column_stack([p[:, :2], plan.surface.height(p[:, 0], p[:, 1]) + 0.005])
        t0 = time.perf_counter()
        path = render_video(build_model(plan.robot, plan.surface), qpos[ok], out / "tracking.mp4",
                            fps=plan.robot.policy_hz / stride, docked=res.series["docked"][::stride][ok],
                            plan_body=on_ground(body), plan_ee=ee, plan_path=on_ground(body_plan[::every]))
        print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB, rendered in {time.perf_counter() - t0:.0f} s)")
    s = res.summary
    print("mean error (m): " + ", ".join(f"{k} {v:.4f}" for k, v in s["mean_error_m"].items()))
    print("max error (m):  " + ", ".join(f"{k} {v:.4f}" for k, v in s["max_error_m"].items()))
    print(f"orientation {s['mean_orientation_error_rad']:.4f} rad, body collision {s['body_collision']}, "
          f"dock break-aways {s['dock_breakaways']}, peak dock force {s['peak_dock_force_N']:.1f} N, "
          f"{s['sim_time_s']:.1f} s simulated in {s['wall_time_s']:.1f} s")
    if "replanning" in s:
        print(_replan_line(s))
    if "events" in s:
        e = s["events"]
        docks = "; ".join(f"{d['arm']} at {d['t']:.2f} s (keep-out {d['keepout']})" for d in e["keepout_docks"])
        print(f"events: final body error to the goal in force {e['final_goal_error_m']:.3f} m, "
              f"{len(e['keepout_docks'])} docks inside a keep-out{': ' + docks if docks else ''}; "
              f"{'LOST' if e['lost'] else 'reached'}")
    if not res.completed:
        print("warning: the simulation became non-finite; the run stopped early (see sim_time_s)")
    print(f"wrote {out}/tracking.json, tracking.npz")
    return 0


def save_result(res: TrackingResult, out: Path, plots: bool = True) -> None:
    """tracking.npz, the figures, then tracking.json, the two files written aside and renamed:
    tracking.json is whole and last, so that it means a complete run (`reproduce --reuse` skips one)."""
    from spacecrawl.paths import atomic_path, write_atomic

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    with atomic_path(out / "tracking.npz") as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **res.series, arm_names=np.array(res.arm_names),
                            controller=np.array(res.controller), plan=np.array(res.plan), seed=np.array(res.seed),
                            randomized=np.array(res.randomized), completed=np.array(res.completed))
    if plots:
        from spacecrawl.evaluate.plots import plot_base, plot_ee

        title = f"{res.plan}: {res.controller}"
        plot_base(res.series, title + " — body pose, planned (dashed) vs achieved", out / "tracking_base.png")
        plot_ee(res.series, res.arm_names, title + " — end-effector positions", out / "tracking_ee.png")
    write_atomic(out / "tracking.json", json.dumps(res.summary, indent=2) + "\n")
