"""`spacecrawl train`: PPO training of the tracking policy (see learn/train.py for the outputs);
`spacecrawl ship`: a run's policy into the package (learn/ship.py)."""

from __future__ import annotations

import argparse
from pathlib import Path

from spacecrawl.errors import SpacecrawlError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("train", help="train the RL tracking policy (PPO, rsl_rl)")
    p.add_argument("--config", default="cpu", help="cpu | paper | path to a training .toml")
    p.add_argument("--iterations", type=int, help="total PPO iterations (counting resumed ones)")
    p.add_argument("--envs", type=int, help="parallel environments")
    p.add_argument("--seed", type=int)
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
        import torch  # noqa: F401
        import rsl_rl  # noqa: F401
    except ModuleNotFoundError as e:
        raise SpacecrawlError(f"training needs the 'learn' extra ({e.name} missing): pip install -e '.[learn]'")
    from spacecrawl.learn.config import load_train_config, with_overrides
    from spacecrawl.learn.train import export_latest, train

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
    if args.export_only:
        export_latest(cfg, args.out, dest=args.export_dir, checkpoint=args.checkpoint)
        return 0
    max_wall = None if args.max_minutes is None else 60.0 * args.max_minutes
    m = train(cfg, args.out, resume=args.resume, max_wall_s=max_wall)
    print(f"done: {m.get('samples', 0)} samples in {m.get('wall_s', 0.0):.0f} s; policy in {args.out / 'export'}")
    return 0
