"""Training throughput of a training config (default `cpu`): samples (policy steps of one
environment) per second for rollout collection (simulation, IK reference, observations,
rewards, policy sampling), for the PPO update, and for both together, as `spacecrawl train`
runs them. Medians over `--iterations` PPO iterations after one warm-up. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import replace

import numpy as np
import torch

import sys
import tempfile
from pathlib import Path

from spacecrawl.learn.config import load_train_config, with_overrides
from spacecrawl.learn.rsl_adapter import build_ppo
from spacecrawl.learn.train import make_env


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="cpu")
    ap.add_argument("--envs", type=int)
    ap.add_argument("--threads", type=int)
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    ap.add_argument("--library", help="plan library directory (configs with targets = 'plans'); missing plans "
                                      "are solved there first (default: the config's, else a temporary one)")
    args = ap.parse_args()
    cfg = with_overrides(load_train_config(args.config), envs=args.envs, n_threads=args.threads)
    # One torch thread: the update is ~10x faster than collection already, and torch threads that
    # spin-wait for a core lose badly on a shared machine (measured 14k vs 0.5k samples/s).
    torch.set_num_threads(1)
    torch.manual_seed(0)
    if args.library:
        cfg = replace(cfg, env=replace(cfg.env, library=replace(cfg.env.library, directory=args.library)))
    env = make_env(cfg, Path(tempfile.mkdtemp(prefix="spacecrawl-bench-")), log=lambda m: print(m, file=sys.stderr))
    alg = build_ppo(env, replace(cfg))
    obs = env.get_observations()
    alg.train_mode()
    n = cfg.envs * cfg.steps_per_env
    coll, upd = [], []
    for it in range(args.iterations + 1):
        t0 = time.perf_counter()
        with torch.inference_mode():
            for _ in range(cfg.steps_per_env):
                obs, rew, dones, extras = env.step(alg.act(obs))
                alg.process_env_step(obs, rew, dones, extras)
            alg.compute_returns(obs)
        t1 = time.perf_counter()
        alg.update()
        t2 = time.perf_counter()
        if it > 0:  # the first iteration warms caches and allocators
            coll.append(t1 - t0)
            upd.append(t2 - t1)
    c, u = float(np.median(coll)), float(np.median(upd))
    out = {"benchmark": "train_throughput", "config": cfg.name, "targets": cfg.env.targets, "envs": cfg.envs, "steps_per_env": cfg.steps_per_env,
           "sim_threads": cfg.n_threads, "torch_threads": 1, "epochs": cfg.ppo.epochs, "mini_batches": cfg.ppo.mini_batches,
           "actor_hidden": list(cfg.policy.actor_hidden), "critic_hidden": list(cfg.policy.critic_hidden),
           "collect_samples_per_s": round(n / c, 1), "update_samples_per_s": round(n / u, 1),
           "total_samples_per_s": round(n / (c + u), 1), "iterations_timed": args.iterations}
    if not args.json:
        print(f"collection {out['collect_samples_per_s']:.0f} samples/s, update {out['update_samples_per_s']:.0f}, "
              f"together {out['total_samples_per_s']:.0f} ({cfg.envs} envs x {cfg.steps_per_env} steps, "
              f"{cfg.n_threads} threads)")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
