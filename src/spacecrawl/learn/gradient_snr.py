"""How much signal a PPO batch carries: the cosine similarity of the policy gradients of independent
rollouts from one checkpoint.

    python -m spacecrawl.learn.gradient_snr --config cpu --checkpoint RUN/checkpoints/latest.pt
        [--rollouts 4] [--run RUN]   (the plan library is RUN/library; RUN defaults to the checkpoint's)

Each rollout is one training batch (envs x steps_per_env samples). Its gradient is that of the
policy-gradient surrogate -A log pi(a|o) with the batch's normalized GAE advantages, at the
checkpoint's weights. If one batch's gradient were mostly signal, independent batches would point
the same way (cosine near 1). If it is mostly noise, they would be nearly orthogonal (cosine near 0),
and the norm of their mean would fall as 1/sqrt(rollouts). Prints one JSON line.

Why: the cpu runs' training curves stayed flat (configs/training/cpu.toml), and this measures
whether a batch of that size can see the effect of its own actions at all.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import sys
from pathlib import Path

import numpy as np

from spacecrawl.errors import SpacecrawlError


def pairwise_cosines(grads: np.ndarray) -> list[float]:
    """Cosine similarity of every pair of rows of (R, P)."""
    unit = grads / np.maximum(np.linalg.norm(grads, axis=1, keepdims=True), 1e-300)
    c = unit @ unit.T
    return [float(c[i, j]) for i in range(len(grads)) for j in range(i + 1, len(grads))]


def gradient_snr(cfg, checkpoint: str | Path, rollouts: int, out: Path, plans: list | None = None) -> dict:
    import torch

    from spacecrawl.learn.rsl_adapter import build_ppo
    from spacecrawl.learn.train import make_env, rollout

    if rollouts < 2:
        raise SpacecrawlError("--rollouts must be at least 2")
    if not Path(checkpoint).is_file():
        raise SpacecrawlError(f"no checkpoint {checkpoint}")
    torch.set_num_threads(1)
    env = make_env(cfg, out, log=lambda s: None, plans=plans)
    with contextlib.redirect_stdout(sys.stderr):  # rsl_rl prints its models; stdout is the JSON line
        alg = build_ppo(env, cfg)
    alg.load(torch.load(checkpoint, weights_only=False)["alg"], None, strict=True)
    alg.train_mode()
    params = [p for n, p in alg.actor.named_parameters() if p.requires_grad and "std" not in n]
    obs = env.get_observations()
    obs = rollout(alg, env, obs, cfg.steps_per_env)  # past the desynchronized first steps
    alg.storage.clear()
    grads = []
    for _ in range(rollouts):
        obs = rollout(alg, env, obs, cfg.steps_per_env)
        with torch.inference_mode():
            alg.compute_returns(obs)
        st = alg.storage
        adv = st.advantages.flatten(0, 1).clone().squeeze(-1)
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
        alg.actor(st.observations.flatten(0, 1).clone(), stochastic_output=True)
        logp = alg.actor.get_output_log_prob(st.actions.flatten(0, 1).clone()).squeeze(-1)
        g = torch.autograd.grad(-(adv * logp).mean(), params)
        grads.append(torch.cat([x.flatten() for x in g]).numpy())
        st.clear()
    G = np.array(grads)
    cos = pairwise_cosines(G)
    return {"checkpoint": str(checkpoint), "rollouts": rollouts, "samples_each": cfg.envs * cfg.steps_per_env,
            "parameters": int(G.shape[1]), "cosine_mean": round(float(np.mean(cos)), 4),
            "cosines": [round(c, 4) for c in cos],
            # 1 for pure signal, 1/sqrt(rollouts) for pure noise
            "mean_grad_norm_ratio": round(float(np.linalg.norm(G.mean(0)) / np.linalg.norm(G, axis=1).mean()), 4),
            "pure_noise_ratio": round(1.0 / np.sqrt(rollouts), 4)}


def main(argv: list[str] | None = None) -> int:
    from spacecrawl.learn.config import load_train_config

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="cpu")
    ap.add_argument("--checkpoint", required=True)
    ap.add_argument("--rollouts", type=int, default=4)
    ap.add_argument("--run", default=None, help="the training run (its plan library); default: the checkpoint's")
    a = ap.parse_args(argv)
    run = Path(a.run) if a.run else Path(a.checkpoint).resolve().parent.parent
    try:
        print(json.dumps(gradient_snr(load_train_config(a.config), a.checkpoint, a.rollouts, run)))
    except SpacecrawlError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
