"""Training throughput of a training config (default `cpu`): samples (policy steps of one
environment) per second for rollout collection (simulation on the training model, the base
controller, observations, rewards, resets, policy sampling), for the PPO update, and for both
together, as `spacecrawl train` runs them; and, in the same run, interleaved with them,
`raw_eval_samples_per_s`: bare `mujoco.batch` stepping of the evaluation model (the robot config
as shipped: RK4, every contact) with the same N, threads and substeps, arms swaying with every dock
engaged. `ratio_vs_raw_eval` = collection / raw evaluation stepping. Medians over `--iterations`
PPO iterations after one warm-up. Prints one JSON line.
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
from spacecrawl.sim.engine import BatchSim
from spacecrawl.sim.thrusters import split_thrust


def raw_eval_rate(sim: BatchSim, steps: int) -> float:
    """Samples/s of bare mujoco.batch stepping: controls written into the rows, nothing read back."""
    ctrl = sim.batch.bind("ctrl")
    rng = np.random.default_rng(0)
    q0 = sim.q_nominal[sim.arm_qadr]
    cmds = [np.hstack([np.broadcast_to(q0 + 0.05 * np.sin(0.1 * k), (sim.n, q0.size)),
                       split_thrust(rng.uniform(-5, 5, (sim.n, 3)), sim.thrust_max)]) for k in range(steps)]
    t0 = time.perf_counter()
    for c in cmds:
        ctrl[:] = c
        sim.batch.step(nstep=sim.substeps)
    return sim.n * steps / (time.perf_counter() - t0)


def _sync(env) -> None:
    """Wait for the GPU's queued work, so that wall times measure it (no-op on the CPU)."""
    if torch.device(env.device).type == "cuda":
        torch.cuda.synchronize(env.device)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="cpu")
    ap.add_argument("--envs", type=int)
    ap.add_argument("--threads", type=int)
    ap.add_argument("--iterations", type=int, default=3)
    ap.add_argument("--raw-steps", type=int, default=16, help="policy steps per raw evaluation-model measurement")
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    ap.add_argument("--library", help="plan library directory (configs with targets = 'plans'); missing plans "
                                      "are solved there first (default: the config's, else a temporary one)")
    ap.add_argument("--backend", choices=("mujoco", "warp"), help="simulator backend (default: the config's)")
    ap.add_argument("--device", help="Warp device of --backend warp (cpu, cuda:0)")
    ap.add_argument("--steps", type=int, help="policy steps per environment and iteration (default: the config's)")
    args = ap.parse_args()
    cfg = with_overrides(load_train_config(args.config), envs=args.envs, n_threads=args.threads)
    if args.backend or args.device:
        cfg = replace(cfg, sim=replace(cfg.sim, backend=args.backend or cfg.sim.backend,
                                       device=args.device or cfg.sim.device))
    if args.steps:
        cfg = replace(cfg, steps_per_env=args.steps)
    # One torch thread: the update is ~10x faster than collection already, and torch threads that
    # spin-wait for a core lose badly on a shared machine (measured 14k vs 0.5k samples/s).
    torch.set_num_threads(1)
    torch.manual_seed(0)
    if args.library:
        cfg = replace(cfg, env=replace(cfg.env, library=replace(cfg.env.library, directory=args.library)))
    env = make_env(cfg, Path(tempfile.mkdtemp(prefix="spacecrawl-bench-")), log=lambda m: print(m, file=sys.stderr))
    alg = build_ppo(env, cfg, env.device)  # PPO where the environment steps, as `spacecrawl train`
    obs = env.get_observations()
    alg.train_mode()
    n = cfg.envs * cfg.steps_per_env
    # the evaluation model: the training env's robot as the robot config ships it, every dock engaged
    ref = BatchSim(env.desc, env.surface, n_envs=cfg.envs, n_threads=cfg.n_threads)
    ref.reset(docked=np.ones((cfg.envs, env.desc.n_arms), bool))
    raw_eval_rate(ref, 2)
    coll, upd, raw, reset_share = [], [], [], []
    for it in range(args.iterations + 1):
        raw.append(raw_eval_rate(ref, args.raw_steps))
        reset0 = getattr(env, "reset_seconds", 0.0)
        _sync(env)
        t0 = time.perf_counter()
        with torch.inference_mode():
            for _ in range(cfg.steps_per_env):
                obs, rew, dones, extras = env.step(alg.act(obs))
                alg.process_env_step(obs, rew, dones, extras)
            alg.compute_returns(obs)
        _sync(env)
        t1 = time.perf_counter()
        alg.update()
        _sync(env)
        t2 = time.perf_counter()
        if it > 0:  # the first iteration warms caches and allocators
            coll.append(t1 - t0)
            upd.append(t2 - t1)
            reset_share.append((getattr(env, "reset_seconds", 0.0) - reset0) / (t1 - t0))
    c, u = float(np.median(coll)), float(np.median(upd))
    r = float(np.median(raw[1:]))
    out = {"benchmark": "train_throughput", "config": cfg.name, "backend": cfg.sim.backend, "device": cfg.sim.device, "targets": cfg.env.targets, "envs": cfg.envs, "steps_per_env": cfg.steps_per_env,
           "sim_threads": cfg.n_threads, "torch_threads": 1, "epochs": cfg.ppo.epochs, "mini_batches": cfg.ppo.mini_batches,
           "actor_hidden": list(cfg.policy.actor_hidden), "critic_hidden": list(cfg.policy.critic_hidden),
           "collect_samples_per_s": round(n / c, 1), "update_samples_per_s": round(n / u, 1),
           "total_samples_per_s": round(n / (c + u), 1), "iterations_timed": args.iterations,
           "raw_eval_samples_per_s": round(r, 1), "ratio_vs_raw_eval": round(n / c / r, 3),
           "samples_per_iteration": n, "reset_share_of_collection": round(float(np.median(reset_share)), 4),
           "train_model": {"integrator": env.sim.desc.integrator, "timestep": env.sim.desc.timestep,
                           "contacts": env.sim.sim_model.contacts, "multiccd": env.sim.sim_model.multiccd,
                           "plane": env.sim.sim_model.plane},
           "eval_model": {"integrator": ref.desc.integrator, "timestep": ref.desc.timestep}}
    if not args.json:
        print(f"collection {out['collect_samples_per_s']:.0f} samples/s, update {out['update_samples_per_s']:.0f}, "
              f"together {out['total_samples_per_s']:.0f} ({cfg.envs} envs x {cfg.steps_per_env} steps, "
              f"{cfg.n_threads} threads); raw evaluation model {out['raw_eval_samples_per_s']:.0f} "
              f"(collection x{out['ratio_vs_raw_eval']:.2f})", file=sys.stderr)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
