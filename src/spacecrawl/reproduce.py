"""`spacecrawl reproduce`: regenerate the paper's case studies, figures and tables in one command.

It chains the stages through their own commands (plan, check, track), so what it produces is
exactly what a user gets from running them by hand, then gathers every plan.json and
tracking.json into `summary.md` / `summary.json` with the paper's numbers alongside, and plots
the tracking errors. `spacecrawl demo` is the short version: case1-x planned and tracked.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

from spacecrawl.errors import SpacecrawlError
from spacecrawl.evaluate.controllers import default_controllers
from spacecrawl.executor import (
    add_cluster_option,
    cli_cluster,
    run_cli_logged,
    run_tasks,
)

CASES = ("case1-x", "case1-xy", "case2-approach")
BODIES = ("base", "LF", "LH", "RF", "RH")
# Paper Table 5 (RL policy) and §5.4 (baselines, case1-x), mean tracking error in m.
PAPER = {
    ("rl", "case1"): {"base": 1.5e-2, "LF": 6.7e-3, "LH": 1.1e-2, "RF": 7.3e-3, "RH": 1.2e-2},
    ("rl", "case2"): {"base": 2.5e-2, "LF": 6.2e-3, "LH": 1.3e-2, "RF": 7.1e-3, "RH": 1.5e-2},
    ("diffik", "case1-x"): {"overall": 9.2e-2},
    ("impedance", "case1-x"): {"overall": 7.6e-2},
}


def register(sub: argparse._SubParsersAction) -> None:
    rep = sub.add_parser("reproduce", help="plan, track and tabulate the paper's case studies (one command)")
    rep.add_argument("--out", type=Path, default=Path("out/reproduce"), help="output folder (default out/reproduce)")
    rep.add_argument("--cases", nargs="+", default=list(CASES), help=f"subset of {', '.join(CASES)}")
    rep.add_argument("--controllers", nargs="+", default=None,
                     help="tracking controllers (default: diffik impedance, plus rl-base and rl when a policy is shipped)")
    rep.add_argument("--no-studies", action="store_true", help="skip the polynomial and contact studies")
    rep.add_argument("--video", action="store_true", help="also render an MP4 of each tracking run")
    rep.add_argument("--reuse", action="store_true",
                     help="keep what an earlier run in --out already wrote (plans, studies, tracking runs) and "
                          "only do what is missing, e.g. after adding a controller or a trained policy")
    rep.add_argument("--jobs", type=int, default=None,
                     help="commands run at once, each in its own process with its log in OUT/logs "
                          f"(default: the machine's cores, at most {MAX_JOBS}; 1: one after another, output shown)")
    rep.add_argument("--seeds", type=int, default=0,
                     help="also track each case with --randomize (Appendix A.3) for seeds 1..N and tabulate "
                          "mean and worst errors (default 0: skip)")
    add_cluster_option(rep)
    rep.set_defaults(func=_reproduce)
    demo = sub.add_parser("demo", help="the main job on built-in defaults: plan case1-x, track it with the "
                                       "shipped learned controller beside a baseline, film it")
    demo.add_argument("--out", type=Path, default=Path("out/demo"))
    demo.add_argument("--controllers", nargs="+", default=None, metavar="NAME",
                      help="controllers to track with, the first one filmed (default: rl and impedance, or "
                           "impedance and diffik where no policy is shipped)")
    demo.add_argument("--no-video", action="store_true", help="skip the MP4 of the run (about a minute to render)")
    demo.set_defaults(func=_demo)


def _run(argv: list[str]) -> None:
    from spacecrawl.cli import main

    print(f"\n$ spacecrawl {' '.join(argv)}", flush=True)
    rc = main(argv)
    if rc != 0:
        raise SpacecrawlError(f"'spacecrawl {' '.join(argv)}' failed (exit {rc}); see its message above")


MAX_JOBS = 4  # a plan takes up to about 1 GB; four at once fit the smallest machine we run on


def _run_all(todo: list[list[str]], jobs: int, logs: Path, cluster: str = "local") -> None:
    """Run independent spacecrawl commands: in this process one after another (jobs = 1), or up to
    `jobs` at once on worker processes, or on a Ray cluster (spacecrawl/executor.py), each writing
    its output to a log in `logs`. A failed command does not stop the others (what they write is
    kept); the failures are reported together."""
    if cluster == "local" and (jobs == 1 or len(todo) <= 1):
        for argv in todo:
            _run(argv)
        return
    logs.mkdir(parents=True, exist_ok=True)
    tasks = [(argv, logs / f"{_log_name(argv, logs.parent)}.log") for argv in todo]
    failed, n = [], len(todo)

    def report(i: int, rc: int, elapsed: float) -> None:
        argv, log = tasks[i]
        line = f"[{i + 1}/{n}] spacecrawl {' '.join(argv)}"
        if rc != 0:
            failed.append(f"'spacecrawl {' '.join(argv)}' (exit {rc}, log {log})")
            tail = log.read_text().strip().splitlines()[-3:]
            print(f"{line}: FAILED, exit {rc}; its log ends:\n    " + "\n    ".join(tail), flush=True)
        else:
            print(f"{line}: done (elapsed {elapsed:.0f} s, ETA {elapsed / (i + 1) * (n - i - 1):.0f} s)", flush=True)

    for _ in run_tasks(run_cli_logged, tasks, jobs, on_done=report, cluster=cluster):
        pass
    if failed:
        raise SpacecrawlError(f"{len(failed)} of {n} commands failed: " + "; ".join(failed))


def _log_name(argv: list[str], root: Path) -> str:
    """A command's log name: its output folder below `root` (tracking/case1-x/rl -> tracking_case1-x_rl),
    else the command and its arguments."""
    if "--out" in argv[:-1]:
        d = Path(argv[argv.index("--out") + 1]).resolve()
        if d.is_relative_to(root.resolve()):
            return "_".join(d.relative_to(root.resolve()).parts)
    return "_".join(Path(a).name for a in argv)


def _default_jobs() -> int:
    return max(1, min(MAX_JOBS, os.cpu_count() or 1))


def _demo(args: argparse.Namespace) -> int:
    out = args.out
    _run(["plan", "case1-x", "--out", str(out / "plan")])
    _run(["check", str(out / "plan")])
    video = not args.no_video
    if video:
        from spacecrawl.robot.render import renderer_problem

        problem = renderer_problem()
        if problem:
            print(f"note: no video of the run: {problem}")
            video = False
    ctrls = args.controllers or (["rl", "impedance"] if "rl" in default_controllers() else ["impedance", "diffik"])
    rows = {}
    for i, name in enumerate(ctrls):
        run_dir = out / f"track_{name}"
        _run(["track", str(out / "plan"), "--controller", name, "--out", str(run_dir)]
             + (["--video"] if video and i == 0 else []))
        rows[name] = json.loads((run_dir / "tracking.json").read_text())["mean_error_m"]
    print(f"\ndemo done: plan and figures in {out / 'plan'}, tracking in "
          + ", ".join(str(out / f"track_{n}") for n in ctrls))
    if video:
        print(f"watch the run: {out / f'track_{ctrls[0]}' / 'tracking.mp4'}")
    bodies = list(rows[ctrls[0]])
    print("\nmean tracking error (mm) | " + " | ".join(f"{b:>5s}" for b in bodies))
    for name, err in rows.items():
        print(f"{name:24s} | " + " | ".join(f"{1e3 * err[b]:5.1f}" for b in bodies))
    return 0


def _reproduce(args: argparse.Namespace) -> int:
    cluster = cli_cluster(args.cluster)
    out: Path = args.out if cluster == "local" else args.out.resolve()  # a cluster worker's cwd is not ours
    t0 = time.perf_counter()
    for case in args.cases:
        if case not in CASES:
            raise SpacecrawlError(f"unknown case '{case}' (choose from {', '.join(CASES)})")
    if args.seeds < 0:
        raise SpacecrawlError(f"--seeds must be >= 0 (got {args.seeds})")
    controllers = args.controllers or default_controllers()
    plans = out / "plans"

    jobs = args.jobs if args.jobs is not None else _default_jobs()
    if jobs < 1:
        raise SpacecrawlError(f"--jobs must be at least 1 (got {jobs})")

    def needed(cmds: list[tuple[list[str], Path]]) -> list[list[str]]:
        """The commands whose result is missing (all of them unless --reuse)."""
        out_cmds = []
        for argv, result in cmds:
            if args.reuse and result.is_file():
                print(f"(reusing {result})")
            else:
                out_cmds.append(argv)
        return out_cmds

    # stage 1: the plans and the studies, independent of each other
    # cold plans: the paper's solves, the same costs on every machine whatever its plan memory holds
    first = [(["plan", case, "--cold", "--out", str(plans / case)], plans / case / "plan.npz") for case in args.cases]
    if "case1-x" in args.cases:
        d = plans / "case1-x-no-thrusters"
        first.append((["plan", "case1-x", "--no-thrusters", "--cold", "--out", str(d)], d / "plan.npz"))
    if not args.no_studies:
        for kind in ("polys", "contacts"):
            d = out / "studies" / kind
            first.append((["study", kind, "--out", str(d)], d / f"study_{kind}.json"))
    _run_all(needed(first), jobs, out / "logs", cluster)
    for case in args.cases:
        _run(["check", str(plans / case)])
    # stage 2: every tracking run, each on a plan of stage 1
    second = []
    for case in args.cases:
        for ctrl in controllers:
            d = out / "tracking" / case / ctrl
            second.append((["track", str(plans / case), "--controller", ctrl, "--out", str(d)]
                           + (["--video"] if args.video else []), d / "tracking.json"))
            for seed in range(1, args.seeds + 1):
                d = out / "randomized" / case / ctrl / f"seed{seed}"
                second.append((["track", str(plans / case), "--controller", ctrl, "--randomize", "--seed", str(seed),
                                "--no-plots", "--out", str(d)], d / "tracking.json"))
    _run_all(needed(second), jobs, out / "logs", cluster)
    summary = summarize(out, args.cases, controllers)
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    (out / "summary.md").write_text(summary_markdown(summary))
    plot_tracking_errors(summary, out / "tracking_errors.png")
    print(f"\nreproduce done in {time.perf_counter() - t0:.0f} s: {out / 'summary.md'}")
    print(summary_markdown(summary))
    return 0


def _load(p: Path) -> dict | None:
    return json.loads(p.read_text()) if p.is_file() else None


def summarize(out: Path, cases, controllers) -> dict:
    plans = {}
    for d in sorted((out / "plans").glob("*")):
        pj = _load(d / "plan.json")
        if pj:
            plans[d.name] = {k: pj.get(k) for k in ("status", "solve_time_s", "iterations", "cost",
                                                    "max_constraint_violation", "final_base_pos_error_m",
                                                    "peak_contact_force_N", "rms_base_acc", "thrusters")}
    tracking = {}
    for case in cases:
        for ctrl in controllers:
            tj = _load(out / "tracking" / case / ctrl / "tracking.json")
            if tj:
                tracking.setdefault(case, {})[ctrl] = {k: tj.get(k) for k in (
                    "mean_error_m", "max_error_m", "mean_orientation_error_rad", "body_collision",
                    "dock_breakaways", "peak_dock_force_N", "wall_time_s")}
    randomized = {}
    for case in cases:
        for ctrl in controllers:
            runs = [_load(p / "tracking.json") for p in sorted((out / "randomized" / case / ctrl).glob("seed*"))]
            runs = [r for r in runs if r]
            if runs:
                errs = {b: [r["mean_error_m"][b] for r in runs if b in r["mean_error_m"]] for b in runs[0]["mean_error_m"]}
                randomized.setdefault(case, {})[ctrl] = {
                    "seeds": len(runs), "mean": {b: sum(v) / len(v) for b, v in errs.items()},
                    "worst": {b: max(v) for b, v in errs.items()},
                    "body_collisions": sum(bool(r["body_collision"]) for r in runs),
                    "dock_breakaways": sum(int(r["dock_breakaways"]) for r in runs)}
    return {"plans": plans, "tracking": tracking, "randomized": randomized}


def summary_markdown(s: dict) -> str:
    lines = ["# spacecrawl reproduction of Belmonte-Baeza et al. (IJRR 2026)", "", "## Plans", "",
             "| plan | status | solve s | iters | final pose err m | peak contact N | RMS body acc m/s² |",
             "|---|---|---|---|---|---|---|"]
    for name, p in s["plans"].items():
        lines.append(f"| {name} | {p['status']} | {_f(p['solve_time_s'], '.2f')} | {p['iterations']} | "
                     f"{_f(p['final_base_pos_error_m'], '.1e')} | {_f(p['peak_contact_force_N'], '.1f')} | "
                     f"{_f(p['rms_base_acc'], '.2e')} |")
    lines += ["", "## Tracking (mean error, m; docs/metrics.md)", "",
              "| case | controller | " + " | ".join(BODIES) + " | collision | breakaways |",
              "|---|---|" + "---|" * len(BODIES) + "---|---|"]
    for case, by_ctrl in s["tracking"].items():
        for ctrl, t in by_ctrl.items():
            errs = t["mean_error_m"] or {}
            lines.append(f"| {case} | {ctrl} | " + " | ".join(_f(errs.get(b), ".1e") for b in BODIES)
                         + f" | {t['body_collision']} | {t['dock_breakaways']} |")
        paper = PAPER.get(("rl", "case2" if case.startswith("case2") else "case1"))
        lines.append(f"| {case} | paper RL (Table 5) | " + " | ".join(_f(paper.get(b), ".1e") for b in BODIES)
                     + " | | |")
    lines += ["", "Paper §5.4 baselines on case1-x: diff IK 9.2e-2 m, IK + impedance 7.6e-2 m.", ""]
    if s.get("randomized"):
        lines += ["## Tracking with Appendix A.3 randomization (mean / worst over seeds, m)", "",
                  "| case | controller | seeds | " + " | ".join(BODIES) + " | collisions | breakaways |",
                  "|---|---|---|" + "---|" * len(BODIES) + "---|---|"]
        for case, by_ctrl in s["randomized"].items():
            for ctrl, r in by_ctrl.items():
                lines.append(f"| {case} | {ctrl} | {r['seeds']} | " + " | ".join(
                    f"{_f(r['mean'].get(b), '.1e')} / {_f(r['worst'].get(b), '.1e')}" for b in BODIES)
                    + f" | {r['body_collisions']} | {r['dock_breakaways']} |")
        lines.append("")
    return "\n".join(lines)


def _f(v, fmt: str) -> str:
    return "–" if v is None else format(v, fmt)


def plot_tracking_errors(s: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    cases = list(s["tracking"])
    if not cases:
        return
    fig, axes = plt.subplots(1, len(cases), figsize=(5 * len(cases), 4), squeeze=False)
    for ax, case in zip(axes[0], cases):
        ctrls = list(s["tracking"][case])
        w = 0.8 / (len(ctrls) + 1)
        x = np.arange(len(BODIES))
        for i, ctrl in enumerate(ctrls):
            errs = s["tracking"][case][ctrl]["mean_error_m"]
            ax.bar(x + i * w, [errs.get(b, np.nan) for b in BODIES], w, label=ctrl)
        paper = PAPER[("rl", "case2" if case.startswith("case2") else "case1")]
        ax.bar(x + len(ctrls) * w, [paper[b] for b in BODIES], w, label="paper RL", color="0.6")
        ax.set_xticks(x + 0.4 - w / 2, BODIES)
        ax.set_yscale("log")
        ax.set_ylabel("mean tracking error (m)")
        ax.set_title(case)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
