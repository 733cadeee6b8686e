"""PPO health from a given actor: how large a step the configured update takes, and whether the
policy gradient carries signal.

Loads an exported actor (policy.pt: its normalizer and MLP weights) into a training config's
algorithm, trains the critic alone on its rollouts for `--warmup` iterations, then runs
`--updates` PPO updates with the actor learning, and prints one JSON line per update: KL
(rollout policy vs updated, whole batch), clip fraction, explained variance, gradient cosine of
two half batches, actor learning rate, action std per group, and the training window errors.

    python benchmarks/ppo_health.py --config direct --policy src/spacecrawl/learn/policy_paper \\
        --library out/library64 --envs 256 --warmup 8 --updates 3 [--set policy.init_std_thrust=0.2]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import torch


def _override(cfg, dotted: str, value: str):
    """cfg with one field (section.field, e.g. ppo.kl_stop or env.randomize_share) replaced."""
    if "." not in dotted:  # a top-level field (envs, n_threads, ...)
        return dataclasses.replace(cfg, **{dotted: type(getattr(cfg, dotted))(json.loads(value))})
    section, field = dotted.split(".", 1)
    sub = getattr(cfg, section)
    old = getattr(sub, field)
    new = type(old)(json.loads(value)) if not isinstance(old, bool) else value.lower() == "true"
    return dataclasses.replace(cfg, **{section: dataclasses.replace(sub, **{field: new})})


def main(argv: list[str] | None = None) -> int:
    from spacecrawl.learn.config import load_train_config
    from spacecrawl.learn.plan_library import load_library
    from spacecrawl.learn.rsl_adapter import build_ppo
    from spacecrawl.learn.train import _init_value_offset, rollout
    from spacecrawl.learn.env import TrackingEnv

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="direct")
    ap.add_argument("--policy", required=True, type=Path, help="export directory holding policy.pt")
    ap.add_argument("--library", required=True, type=Path)
    ap.add_argument("--plans", type=int, default=64)
    ap.add_argument("--envs", type=int, default=256)
    ap.add_argument("--warmup", type=int, default=8)
    ap.add_argument("--updates", type=int, default=3)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE")
    args = ap.parse_args(argv)

    cfg = load_train_config(args.config)
    cfg = dataclasses.replace(cfg, envs=args.envs, seed=args.seed, imitation=dataclasses.replace(cfg.imitation, rounds=1))
    for s in args.set:
        k, v = s.split("=", 1)
        cfg = _override(cfg, k, v)
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(1)
    plans = load_library(sorted(args.library.glob("plan_*"))[: args.plans])
    env = TrackingEnv(cfg.env, cfg.envs, plans, n_threads=cfg.n_threads, seed=cfg.seed, sim_model=cfg.sim.model())
    alg = build_ppo(env, cfg)
    state = torch.load(args.policy / "policy.pt", map_location="cpu", weights_only=True)  # learn/policy_file.py
    own = alg.actor.state_dict()
    own.update({k: v for k, v in state.items() if k in own})
    alg.actor.load_state_dict(own)
    if cfg.ppo.anchor_weight > 0:
        alg.set_anchor()
    alg.train_mode()
    obs = env.get_observations()
    for it in range(args.warmup + args.updates):
        t0 = time.time()
        body, ee, terms = [], [], {}

        def record(rew, extras):
            body.append(extras["log"]["/track/body_err"])
            ee.append(extras["log"]["/track/ee_err"])
            for k, v in extras["log"].items():
                if k.startswith("/reward/"):
                    terms.setdefault(k[1:], []).append(v)

        rewards = []
        with torch.inference_mode():
            obs = rollout(alg, env, obs, cfg.steps_per_env, lambda r, e: (rewards.append(r.mean()), record(r, e)))
            if it == 0:
                _init_value_offset(alg, float(torch.stack(rewards).mean()), cfg.ppo.gamma)
            alg.compute_returns(obs)
        alg.train_actor = it >= args.warmup
        for p in alg.actor.parameters():
            p.requires_grad_(alg.train_actor)
        out = alg.update()
        row = {"iteration": it, "actor_learns": alg.train_actor, "wall_s": round(time.time() - t0, 2),
               "body_err": float(torch.as_tensor(body, dtype=torch.float64).mean()),
               "ee_err": float(torch.as_tensor(ee, dtype=torch.float64).mean()),
               **{k: round(v, 6) if isinstance(v, float) else v for k, v in out.items()},
               **{k: round(float(torch.as_tensor(v, dtype=torch.float64).mean()), 5) for k, v in terms.items()},
               "set": args.set}
        print(json.dumps(row), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
