"""`spacecrawl train`: PPO training of the tracking policy (see learn/train.py for the outputs),
one run or one per seed (`--seeds`, through spacecrawl/executor.py); `spacecrawl ship`: a run's
policy into the package (learn/ship.py)."""

from __future__ import annotations

import argparse
from pathlib import Path

from spacecrawl.errors import SpacecrawlError
from spacecrawl.executor import (
    add_cluster_option,
    cli_cluster,
    run_cli_logged,
    run_tasks,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the RL tracking policy (PPO, rsl_rl)")
    p.add_argument("--config", default="cpu", help="cpu | paper | path to a training .toml")
    p.add_argument("--iterations", type=int, help="total PPO iterations (counting resumed ones)")
    p.add_argument("--envs", type=int, help="parallel environments")
    p.add_argument("--seed", type=int)
    p.add_argument("--seeds", type=int, nargs="+", metavar="N",
                   help="one run per seed, each into OUT/seed_<N> as `train --seed N --out OUT/seed_<N>` would, "
                        "--jobs at once or on --cluster, each with its log in OUT/logs; the seeds share one plan "
                        "library, solved first")
    p.add_argument("--jobs", type=int, default=1, help="with --seeds: trainings at once, each in its own process "
                                                       "(default 1: one after another)")
    add_cluster_option(p)
    p.add_argument("--threads", type=int, help="simulation and torch threads")
    p.add_argument("--max-minutes", type=float, help="stop (checkpoint, export) after this wall time")
    p.add_argument("--backend", choices=("mujoco", "warp"),
                   help="simulator backend (default: the config's [sim] backend, mujoco)")
    p.add_argument("--device", help="Warp device of --backend warp: cpu or cuda:0 (default: the config's)")
    p.add_argument("--library", type=Path,
                   help="plan library directory to train on (targets = 'plans'; missing plans are solved there "
                        "first; default: with --resume or --export-only the run's own (OUT/config.json), "
                        "else the config's, else OUT/library)")
    p.add_argument("--out", required=True, type=Path)
    p.add_argument("--resume", action="store_true", help="continue from OUT/checkpoints/latest.pt")
    p.add_argument("--export-only", action="store_true",
                   help="export OUT/checkpoints/latest.pt to OUT/export without training (e.g. after a kill)")
    p.add_argument("--checkpoint", type=Path, help="with --export-only: this checkpoint instead of latest.pt")
    p.add_argument("--export-dir", type=Path, help="with --export-only: write the export here instead of OUT/export")
    p.set_defaults(func=_train, renders=False)

    from spacecrawl.learn import ship

    ship.register(sub)


def _train(args: argparse.Namespace) -> int:
    try:
        import rsl_rl  # noqa: F401
        import torch  # noqa: F401
    except ModuleNotFoundError as e:
        raise SpacecrawlError(f"training needs the 'learn' extra ({e.name} missing): pip install -e '.[learn]'")
    if args.seeds is not None:
        return _train_seeds(args)
    from spacecrawl.learn.train import export_latest, train

    cfg = _config(args)
    if args.export_only:
        export_latest(cfg, args.out, dest=args.export_dir, checkpoint=args.checkpoint)
        return 0
    max_wall = None if args.max_minutes is None else 60.0 * args.max_minutes
    m = train(cfg, args.out, resume=args.resume, max_wall_s=max_wall)
    print(f"done: {m.get('samples', 0)} samples in {m.get('wall_s', 0.0):.0f} s; policy in {args.out / 'export'}")
    return 0


def _config(args: argparse.Namespace):
    """The training config of the command line: the named config, its overrides, the library."""
    from spacecrawl.learn.config import load_train_config, with_overrides

    for name in ("iterations", "envs", "threads"):
        v = getattr(args, name)
        if v is not None and v < 1:
            raise SpacecrawlError(f"--{name} must be >= 1 (got {v})")
    cfg = with_overrides(load_train_config(args.config), envs=args.envs, iterations=args.iterations,
                         seed=args.seed, n_threads=args.threads)
    if args.backend or args.device:
        from dataclasses import replace

        cfg = replace(cfg, sim=replace(cfg.sim, backend=args.backend or cfg.sim.backend,
                                       device=args.device or cfg.sim.device))
    library = args.library
    if library is None and (args.export_only or args.resume):  # the library the run trained on
        from spacecrawl.learn.train import recorded_library

        library = recorded_library(args.out)
    if library is not None:
        from dataclasses import replace

        cfg = replace(cfg, env=replace(cfg.env, library=replace(cfg.env.library, directory=str(library))))
    if cfg.sim.backend == "warp":
        from spacecrawl.sim.warp_batch import require_warp, warp_device

        require_warp()  # a one-line error naming the extra, before any work
        warp_device(cfg.sim.device)  # and one naming the devices there are
    return cfg


def _train_seeds(args: argparse.Namespace) -> int:
    """`train --seeds N [N ...]`: one training a task, each `spacecrawl train ... --seed N --out
    OUT/seed_<N>` with its output in OUT/logs/seed_<N>.log. The plan library they share is solved
    first (on the same executor), so the trainings do not solve it side by side."""
    from dataclasses import replace

    from spacecrawl.learn.plan_library import build_library

    if args.seed is not None or args.export_only:
        raise SpacecrawlError("--seeds trains one run per seed: drop --seed / --export-only "
                              "(export a run with --out OUT/seed_N --export-only)")
    if len(set(args.seeds)) != len(args.seeds):
        raise SpacecrawlError(f"--seeds {' '.join(map(str, args.seeds))} names a seed twice")
    if args.jobs < 1:
        raise SpacecrawlError(f"--jobs must be at least 1 (got {args.jobs})")
    cluster = cli_cluster(args.cluster)
    args.out = args.out.resolve()  # absolute in every seed's command line: a cluster worker's cwd is not ours
    if args.library is not None:
        args.library = args.library.resolve()
    runs = {s: args.out / f"seed_{s}" for s in args.seeds}
    for out in runs.values():  # before any work: a finished run is not trained over
        if not args.resume and (out / "checkpoints" / "latest.pt").is_file():
            raise SpacecrawlError(f"{out} already holds a training run; pass --resume or choose another --out")
    cfg = _config(args)
    library = None
    if cfg.env.targets == "plans" and not args.resume:
        library = Path(cfg.env.library.directory or args.out / "library").resolve()
        build_library(library, replace(cfg.env.library, directory=str(library)), jobs=args.jobs, cluster=cluster)
    logs = args.out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    tasks = [(_seed_argv(args, seed, out, library), logs / f"seed_{seed}.log") for seed, out in runs.items()]
    print(f"training seeds {' '.join(map(str, args.seeds))} into {args.out}/seed_<N> "
          f"({'local, ' + str(args.jobs) + ' at once' if cluster == 'local' else cluster}); logs in {logs}", flush=True)
    failed = []

    def report(i: int, rc: int, elapsed: float) -> None:
        seed, log = args.seeds[i], tasks[i][1]
        if rc != 0:
            failed.append(f"seed {seed} (exit {rc}, log {log})")
            tail = log.read_text().strip().splitlines()[-3:]
            print(f"[{i + 1}/{len(tasks)}] seed {seed}: FAILED, exit {rc}; its log ends:\n    " + "\n    ".join(tail),
                  flush=True)
        else:
            print(f"[{i + 1}/{len(tasks)}] seed {seed}: done in {runs[seed]} (elapsed {elapsed:.0f} s)", flush=True)

    threads = args.threads or cfg.n_threads
    for _ in run_tasks(train_run, tasks, args.jobs, on_done=report, cluster=cluster, cpus=threads):
        pass
    if failed:
        raise SpacecrawlError(f"{len(failed)} of {len(tasks)} trainings failed: " + "; ".join(failed))
    return 0


def _seed_argv(args: argparse.Namespace, seed: int, out: Path, library: Path | None) -> list[str]:
    """The `spacecrawl train` command line of one seed's run: this one's options, --seed, --out."""
    argv = ["train", "--config", str(args.config), "--seed", str(seed), "--out", str(out)]
    for name in ("iterations", "envs", "threads", "max_minutes", "backend", "device"):
        v = getattr(args, name)
        if v is not None:
            argv += [f"--{name.replace('_', '-')}", str(v)]
    if library is not None or args.library is not None:
        argv += ["--library", str(library or args.library)]
    return argv + (["--resume"] if args.resume else [])


def train_run(argv: list[str], log: Path) -> int:
    """One seed's training (the task of `train --seeds`): `spacecrawl ARGV` with its output in
    `log`; its exit status. Run again after its worker died (a Ray retry), it resumes from the
    run's last checkpoint (written atomically) instead of refusing the run it started."""
    out = Path(argv[argv.index("--out") + 1])
    if "--resume" not in argv and (out / "checkpoints" / "latest.pt").is_file():
        argv = [*argv, "--resume"]
    return run_cli_logged(argv, log)
