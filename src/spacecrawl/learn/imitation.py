"""A warm start for the direct formulation: the actor imitates the impedance controller (DAgger).

Why: the paper's direct policy (joint targets about the nominal stance plus thrust, no base
controller) learns to crawl from scratch on 4.9e9 samples; on 2 CPU cores a run gets ~3e7, and
from scratch its mean body error was still 23 cm after 2 h. The impedance controller on previewed
targets (control/lead.py) already crawls in that same action space (its joint targets and thrust
are a direct action), so the actor is first regressed onto it, then PPO fine-tunes it with the
A.2 rewards. Not in the paper; `[imitation] rounds = 0` is the paper's start.

DAgger (Ross et al. 2011): round 0 lets the expert act and records (observation, expert action)
pairs; every later round lets the actor act (its mean action) and labels the states it visits
with the expert's action, so the data covers the states the actor's own errors lead to. After
each round the actor's MLP is fitted to the aggregate by mean squared error, and its observation
normalizer learns the round's observations. The fit takes many small Adam steps, not a few epochs
of large batches, which left the actor's joint targets about 0.1 rad off (docs/decisions.md,
"DAgger imitation"). Only the actor's mean changes: its exploration noise stays at `policy.init_std` for PPO.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
from tensordict import TensorDict


@dataclass(frozen=True)
class ImitationConfig:
    rounds: int = 0  # DAgger rounds before PPO; 0: none (the paper)
    steps_per_round: int = 64  # policy steps of every environment per round
    gradient_steps: int = 1500  # Adam steps on the aggregate after each round
    batch_size: int = 1024  # samples per gradient step (drawn uniformly from the aggregate)
    learning_rate: float = 1e-3  # Adam
    max_samples: int = 1_000_000  # the aggregate keeps the newest this many


def imitate(alg, env, cfg: ImitationConfig, expert_options, log: Callable[[str], None] = print,
            on_round: Callable[[dict], None] | None = None, fit_threads: int = 1) -> dict:
    """Fit `alg`'s actor to the impedance expert (`expert_options`: control/lead.py LeadOptions)
    on `env` (direct actions) for cfg.rounds DAgger rounds. Returns the samples collected and the
    wall time; `on_round(row)` sees every round's row. fit_threads: torch threads of the fit."""
    actor = alg.actor
    env.attach_expert(expert_options)
    opt = torch.optim.Adam(actor.mlp.parameters(), lr=cfg.learning_rate)
    xs: list[torch.Tensor] = []
    ys: list[torch.Tensor] = []
    obs = env.get_observations()
    t_start = time.time()
    samples = 0
    for r in range(cfg.rounds):
        x_round, y_round, rewards, body, ee = [], [], [], [], []
        with torch.inference_mode():
            for _ in range(cfg.steps_per_round):
                x_round.append(obs["policy"].float())
                y_round.append(env.expert_action.float())
                action = env.expert_action if r == 0 else actor(obs)
                obs, rew, _, extras = env.step(action)
                rewards.append(rew.mean())
                body.append(extras["log"]["/track/body_err"])
                ee.append(extras["log"]["/track/ee_err"])
        x, y = torch.cat(x_round).clone(), torch.cat(y_round).clone()
        samples += len(x)
        actor.train()
        actor.update_normalization(TensorDict({"policy": x}, batch_size=[len(x)]))
        xs.append(x)
        ys.append(y)
        while sum(len(v) for v in xs) - len(xs[0]) >= cfg.max_samples:  # keep the newest
            xs.pop(0)
            ys.pop(0)
        # the simulator is idle while the actor is fitted: the fit may use its cores (measured: the
        # fit is ~95 % of a round on one torch thread)
        threads = torch.get_num_threads()
        torch.set_num_threads(fit_threads)
        try:
            loss = _fit(actor, torch.cat(xs), torch.cat(ys), cfg, opt)
        finally:
            torch.set_num_threads(threads)
        elapsed = time.time() - t_start
        row = {"phase": "imitation", "iteration": r - cfg.rounds, "samples": samples, "wall_s": elapsed,
               "step_reward": float(torch.stack(rewards).mean()),
               "track/body_err": float(torch.as_tensor(body, dtype=torch.float64).mean()),
               "track/ee_err": float(torch.as_tensor(ee, dtype=torch.float64).mean()),
               "imitation/mse": loss, "imitation/actor_acted": r > 0}
        if on_round is not None:
            on_round(row)
        eta = elapsed / (r + 1) * (cfg.rounds - r - 1)
        log(f"imitation {r + 1}/{cfg.rounds} | {'actor' if r else 'expert'} acted | "
            f"body {100 * row['track/body_err']:5.2f} cm | ee {100 * row['track/ee_err']:5.2f} cm | "
            f"mse {loss:.4f} | {sum(len(v) for v in xs)} samples kept | ETA {int(eta)} s")
    env.expert = None  # PPO pays for no expert
    return {"samples": samples, "wall_s": time.time() - t_start}


def _fit(actor, x: torch.Tensor, y: torch.Tensor, cfg: ImitationConfig, opt) -> float:
    """cfg.gradient_steps Adam steps of mini-batch MSE of the actor's mean action on mini-batches
    drawn uniformly from the aggregate; the mean loss of the last tenth of them."""
    gen = torch.Generator().manual_seed(len(x))
    losses: list[float] = []
    for _ in range(cfg.gradient_steps):
        i = torch.randint(len(x), (min(cfg.batch_size, len(x)),), generator=gen)
        loss = torch.nn.functional.mse_loss(actor.mlp(actor.obs_normalizer(x[i])), y[i])
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(loss.item())
    tail = losses[-max(1, len(losses) // 10):]
    return float(np.mean(tail)) if losses else 0.0
