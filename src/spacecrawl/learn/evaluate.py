"""Deterministic evaluation of a policy in the training environment, against the residual
reference (IK joints + feed-forward thrust, i.e. a zero action): the quick check of whether
training improved on what the policy was initialized to.

    python -m spacecrawl.learn.evaluate [POLICY|zero] [--config cpu] [--body-range 0.5]
           [--approach-share 0.0] [--envs 32] [--seed 123]

Prints one JSON line: mean body and EE tracking errors over one full episode of every env,
body collisions and dock break-aways.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from spacecrawl.learn.config import load_train_config
from spacecrawl.learn.env import SpaceCrawlEnv


def evaluate(policy: str | Path | None, config: str = "cpu", body_range: float = 0.0, approach_share: float = 0.0,
             n_envs: int = 32, seed: int = 123) -> dict:
    """policy: an exported policy.pt (or its directory), or None for the zero-residual reference."""
    torch.set_num_threads(1)
    cfg = load_train_config(config).env
    cfg = replace(cfg, crawl=replace(cfg.crawl, approach_share=approach_share),
                  curriculum=replace(cfg.curriculum, start=body_range))
    env = SpaceCrawlEnv(cfg, n_envs, n_threads=1, seed=seed)
    env.episode_length_buf[:] = 0  # one synchronized episode per env
    env._reset_envs(np.arange(n_envs))
    obs = env._observe()
    net = None
    if policy is not None:
        p = Path(policy)
        net = torch.jit.load(str(p / "policy.pt" if p.is_dir() else p)).eval()
    body, ee, coll, brk = [], [], 0.0, 0.0
    with torch.inference_mode():
        for _ in range(env.max_episode_length - 1):
            a = net(obs["policy"]) if net is not None else torch.zeros(n_envs, env.num_actions)
            obs, _, _, ex = env.step(a)
            log = ex["log"]
            body.append(log["/track/body_err"])
            ee.append(log["/track/ee_err"])
            coll += log["/events/body_collision"] * n_envs
            brk += log["/events/dock_broken"] * n_envs
    return {"policy": str(policy) if policy is not None else "zero-residual reference", "config": config,
            "body_range_m": body_range, "approach_share": approach_share, "envs": n_envs, "seed": seed,
            "mean_body_err_m": round(float(np.mean(body)), 4), "mean_ee_err_m": round(float(np.mean(ee)), 4),
            "body_collisions": int(round(coll)), "dock_break_steps": int(round(brk))}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("policy", nargs="?", default="zero")
    ap.add_argument("--config", default="cpu")
    ap.add_argument("--body-range", type=float, default=0.0)
    ap.add_argument("--approach-share", type=float, default=0.0)
    ap.add_argument("--envs", type=int, default=32)
    ap.add_argument("--seed", type=int, default=123)
    a = ap.parse_args()
    print(json.dumps(evaluate(None if a.policy == "zero" else a.policy, a.config, a.body_range, a.approach_share,
                              a.envs, a.seed)))


if __name__ == "__main__":
    main()
