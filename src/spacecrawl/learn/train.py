"""PPO training, readable top to bottom: build env and algorithm, (resume,) collect, update,
log, checkpoint, export.

Output directory layout:
    OUT/config.json          the resolved TrainConfig
    OUT/metrics.jsonl        one line per iteration (rewards per term, errors, throughput)
    OUT/tb/                  TensorBoard
    OUT/checkpoints/model_<it>.pt, latest.pt   (latest.pt is what --resume reads)
    OUT/export/policy.pt (the actor's tensors), policy.onnx, policy.json (what learn/controller.py needs)
    OUT/curve.png            reward and tracking error over samples
"""

from __future__ import annotations

import dataclasses
import datetime
import json
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from spacecrawl.errors import SpacecrawlError
from spacecrawl.learn.config import TrainConfig
from spacecrawl.learn.ppo import explained_variance
from spacecrawl.learn.residual import ACTION_CLIP
from spacecrawl.learn.rsl_adapter import build_ppo
from spacecrawl.paths import atomic_path

LOSS_KEYS = ("value", "surrogate", "entropy", "anchor")  # logged as loss/<name>; the rest of an update's report as ppo/<name>
KEEP_CHECKPOINTS = 1000  # every checkpoint: the shipped one is picked among them on held-out plans


def config_dict(cfg: TrainConfig) -> dict:
    return json.loads(json.dumps(dataclasses.asdict(cfg), default=lambda o: dict(o)))


def train(cfg: TrainConfig, out: Path, resume: bool = False, log: Callable[[str], None] = print,
          max_wall_s: float | None = None, plans: list | None = None) -> dict:
    """Train for cfg.iterations (total, counting resumed ones); returns the last iteration's metrics.
    `plans` (TrackPlans at the control rate) replaces the config's plan library when targets = "plans"."""
    out = Path(out)
    ckpt_dir = out / "checkpoints"
    if out.exists() and any(out.iterdir()) and not resume and (ckpt_dir / "latest.pt").exists():
        raise SpacecrawlError(f"{out} already holds a training run; pass --resume or choose another --out")
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(cfg.seed)
    # One torch thread: the update is ~10x faster than collection already, and torch threads that
    # spin-wait for a core lose badly on a shared machine (measured 14k vs 0.5k samples/s).
    torch.set_num_threads(1)

    env = make_env(cfg, out, log, plans)
    alg = build_ppo(env, cfg, env.device)  # PPO where the environment steps (a GPU with the warp backend)
    start_it, samples, wall_before = 0, 0, 0.0
    imitation_samples, actor_start = 0, None  # actor_start: the first iteration in which the actor learns
    if resume:
        if not (ckpt_dir / "latest.pt").exists():
            raise SpacecrawlError(f"--resume: no checkpoint in {ckpt_dir}")
        ck = torch.load(ckpt_dir / "latest.pt", weights_only=True)
        alg.load(ck["alg"], None, strict=True)
        if env.curriculum is not None:
            env.curriculum.load_state_dict(ck["curriculum"])
        env.rng.bit_generator.state = ck["env_rng"]
        if ck.get("env_gen") is not None and hasattr(env, "gen"):
            env.gen.set_state(ck["env_gen"])
        torch.set_rng_state(ck["torch_rng"])
        start_it, samples, wall_before = ck["iteration"] + 1, ck["samples"], ck["wall_s"]
        imitation_samples, actor_start = ck.get("imitation_samples", 0), ck.get("actor_start")
        _truncate_metrics(out / "metrics.jsonl", ck["iteration"])
        log(f"resumed from iteration {ck['iteration']} ({samples} samples{_range_text(env)})")
    (out / "config.json").write_text(json.dumps(config_dict(cfg), indent=1))
    if cfg.imitation.rounds and not resume:  # the direct actor's warm start (learn/imitation.py)
        from spacecrawl.learn.imitation import imitate

        def on_round(row: dict) -> None:
            with open(out / "metrics.jsonl", "a") as f:
                f.write(json.dumps(row) + "\n")

        im = imitate(alg, env, cfg.imitation, cfg.env.base, log, on_round, fit_threads=cfg.n_threads)
        samples, wall_before = im["samples"], im["wall_s"]
        imitation_samples = samples
        if cfg.ppo.anchor_weight > 0:
            alg.set_anchor()  # PPO is pulled back to what the imitation learned, less and less
        _save(ckpt_dir, -1, alg, env, samples, wall_before, imitation_samples, None)  # model_0.pt: PPO starts here

    from torch.utils.tensorboard import SummaryWriter
    writer = SummaryWriter(str(out / "tb"), purge_step=start_it)
    ep_returns: deque[float] = deque(maxlen=200)
    ep_body: deque[float] = deque(maxlen=200)
    ep_ee: deque[float] = deque(maxlen=200)
    obs = env.get_observations()
    alg.train_mode()
    t_start = time.time()
    metrics: dict = {}
    for it in range(start_it, cfg.iterations):
        t0 = time.time()
        step_logs: dict[str, list] = {}
        rewards = []
        def record(rew: torch.Tensor, extras: dict) -> None:  # tensors: read once per iteration, not per step
            rewards.append(rew.mean())
            for k, v in extras["log"].items():
                step_logs.setdefault(k, []).append(v)
            if "episode" in extras:
                ep = extras["episode"]
                ep_returns.extend(ep["return"].tolist())
                ep_body.extend(ep["body_err"].tolist())
                ep_ee.extend(ep["ee_err"].tolist())

        with torch.inference_mode():
            obs = rollout(alg, env, obs, cfg.steps_per_env, record)
            mean_reward = float(torch.stack(rewards).mean())
            if it == 0:  # a fresh run (a resumed one starts later)
                _init_value_offset(alg, mean_reward, cfg.ppo.gamma)
            alg.compute_returns(obs)
        t1 = time.time()
        ev = explained_variance(alg.storage.values.flatten(), alg.storage.returns.flatten())
        if actor_start is None and _warmup_done(cfg.ppo, it, ev):
            actor_start = it
        alg.train_actor = actor_start is not None
        for p in alg.actor.parameters():
            p.requires_grad_(alg.train_actor)
        losses = alg.update()
        t2 = time.time()

        n = cfg.envs * cfg.steps_per_env
        samples += n
        done_it = it - start_it + 1
        elapsed = time.time() - t_start
        eta = elapsed / done_it * (cfg.iterations - it - 1)
        metrics = {
            "iteration": it, "samples": samples, "wall_s": wall_before + elapsed,
            "step_reward": mean_reward,
            "episode_return": float(np.mean(ep_returns)) if ep_returns else None,
            "episode_body_err": float(np.mean(ep_body)) if ep_body else None,
            "episode_ee_err": float(np.mean(ep_ee)) if ep_ee else None,
            **{k.lstrip("/"): float(torch.as_tensor(v, dtype=torch.float64).mean()) if not torch.is_tensor(v[0])
               else float(torch.stack(v).double().mean()) for k, v in step_logs.items()},
            "collect_sps": n / (t1 - t0), "update_sps": n / (t2 - t1), "total_sps": n / (t2 - t0),
            "learning_rate": alg.learning_rate, "action_std": float(alg.get_policy().output_std.detach().mean()),
            "actor_learns": alg.train_actor,
            **{f"loss/{k}": float(losses[k]) for k in LOSS_KEYS if k in losses},
            **{f"ppo/{k}": float(v) for k, v in losses.items() if k not in LOSS_KEYS},
        }
        for k, v in metrics.items():
            if isinstance(v, float) and k not in ("iteration",):
                writer.add_scalar(k, v, it)
        with open(out / "metrics.jsonl", "a") as f:
            f.write(json.dumps(metrics) + "\n")
        log(f"it {it + 1}/{cfg.iterations} | reward/step {metrics['step_reward']:7.3f} | "
            f"body {100 * metrics['track/body_err']:5.2f} cm | ee {100 * metrics['track/ee_err']:5.2f} cm | "
            f"{'actor' if alg.train_actor else 'critic only'}: kl {losses['kl']:.4f} clip {losses['clip_fraction']:.3f} "
            f"ev {losses['explained_variance']:.2f} lr {alg.learning_rate:.1e} | "
            f"{_range_text(env)}{metrics['total_sps']:5.0f} sps "
            f"(collect {metrics['collect_sps']:.0f}, update {metrics['update_sps']:.0f}) | "
            f"ETA {datetime.timedelta(seconds=int(eta))}")

        last = it == cfg.iterations - 1 or (max_wall_s is not None and elapsed >= max_wall_s)
        if (it + 1) % cfg.save_interval == 0 or last:
            _save(ckpt_dir, it, alg, env, samples, wall_before + elapsed, imitation_samples, actor_start)
        if last:
            break
    writer.close()
    export(alg, cfg, out / "export", env, iteration=it + 1, samples=samples, imitation_samples=imitation_samples)
    plot_metrics(out / "metrics.jsonl", out / "curve.png")
    return metrics


def rollout(alg, env, obs, steps: int, on_step: Callable[[torch.Tensor, dict], None] | None = None):
    """Run every env `steps` policy steps into the algorithm's rollout storage (returns not yet
    computed); `on_step(rewards, extras)` sees each step. Returns the last observation."""
    with torch.inference_mode():
        for _ in range(steps):
            obs, rew, dones, extras = env.step(alg.act(obs))
            alg.process_env_step(obs, rew, dones, extras)
            if on_step is not None:
                on_step(rew, extras)
    return obs


def export_latest(cfg: TrainConfig, out: Path, log: Callable[[str], None] = print, checkpoint: Path | None = None,
                  dest: Path | None = None, plans: list | None = None) -> Path:
    """Export a run's checkpoint (default: latest.pt) without training, e.g. while it still trains
    or after it was killed: OUT/export (or dest) gets policy.pt, policy.onnx and policy.json."""
    out = Path(out)
    ck_path = Path(checkpoint) if checkpoint else out / "checkpoints" / "latest.pt"
    if not ck_path.is_file():
        raise SpacecrawlError(f"no checkpoint at {ck_path}")
    torch.set_num_threads(1)
    ck = torch.load(ck_path, weights_only=True)
    cfg = dataclasses.replace(cfg, envs=1)  # exporting reads the weights only
    env = make_env(cfg, out, log, plans)
    alg = build_ppo(env, cfg, env.device)
    alg.load(ck["alg"], None, strict=True)
    dest = Path(dest) if dest else out / "export"
    export(alg, cfg, dest, env, iteration=ck["iteration"] + 1, samples=ck["samples"],
           imitation_samples=ck.get("imitation_samples", 0))
    log(f"exported iteration {ck['iteration'] + 1} ({ck['samples']} samples) to {dest}")
    return dest


def recorded_library(out: Path) -> Path | None:
    """The plan library directory a run in `out` trained on (its config.json), if it still exists:
    exporting or resuming the run then reads those plans instead of solving a new library in
    OUT/library (the config's plans: 64 for `cpu`, about 8 minutes)."""
    try:
        d = json.loads((Path(out) / "config.json").read_text())["env"]["library"]["directory"]
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return Path(d) if d and Path(d).is_dir() else None


def make_env(cfg: TrainConfig, out: Path, log: Callable[[str], None] = print, plans: list | None = None):
    """The training environment on the config's target source: planner windows (a plan library,
    solved once into its directory) or synthetic crawls (drawn from the run's seed)."""
    from spacecrawl.learn.env import TrackingEnv

    levels = None
    if cfg.env.targets == "crawl":
        from spacecrawl.learn.crawl_library import crawl_levels, crawl_plans
        from spacecrawl.robot import load_robot

        steps = crawl_levels(cfg.env.crawl, cfg.env.curriculum.step)
        plans, levels = crawl_plans(load_robot(cfg.env.crawl.robot), None, cfg.env.crawl, steps,
                                    cfg.env.crawl.plans_per_level, cfg.seed)
        log(f"training on {len(plans)} synthetic crawls, {len(steps)} curriculum levels up to "
            f"{steps[-1]:.1f} m")
    elif plans is None:
        from spacecrawl.learn.plan_library import build_library, load_library

        lib = cfg.env.library
        plans = load_library(build_library(Path(lib.directory) if lib.directory else out / "library", lib, log,
                                           jobs=cfg.n_threads))  # one plan per core
        log(f"training on {len(plans)} library plans ({sum(p.n_samples for p in plans) * plans[0].dt:.0f} s "
            "of motion)")
    return TrackingEnv(cfg.env, cfg.envs, plans, n_threads=cfg.n_threads, seed=cfg.seed,
                       sim_model=cfg.sim.model(), backend=cfg.sim.backend, sim_device=cfg.sim.device,
                       device=_torch_device(cfg), levels=levels)


def _torch_device(cfg: TrainConfig) -> str:
    """Where observations, rewards and PPO live: the Warp device on the warp backend, else the CPU."""
    if cfg.sim.backend != "warp":
        return "cpu"
    from spacecrawl.sim.warp_batch import require_warp, warp_device

    _, wp = require_warp()
    return str(torch.device(wp.device_to_torch(warp_device(cfg.sim.device))))


def _range_text(env) -> str:
    return "" if env.curriculum is None else f"range {env.curriculum.body_range:.1f} m | "


def _init_value_offset(alg, mean_reward: float, gamma: float) -> None:
    """Start the critic at the return level of the first rollout.

    The paper's log tracking rewards are positive, about 10 per step, so returns are O(1000)
    (r / (1 - gamma)). A critic initialized at zero spends most of a short training run learning
    that constant through its output bias; starting the bias there (and shifting the first
    rollout's stored values alike) leaves it to learn only how values differ between states.
    """
    offset = mean_reward / (1.0 - gamma)
    head = [m for m in alg.critic.mlp.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.inference_mode(False), torch.no_grad():  # a parameter: edit it outside inference mode
        head.bias += offset
    alg.storage.values += offset  # stored during the rollout, in inference mode


def _warmup_done(ppo, it: int, explained_var: float) -> bool:
    """Whether the actor may learn at iteration `it`: after `critic_warmup` iterations, and once the
    critic explains `critic_warmup_ev` of the rollout's returns (or `critic_warmup_max` iterations
    have passed)."""
    if it < ppo.critic_warmup:
        return False
    if ppo.critic_warmup_ev <= 0:
        return True
    return explained_var >= ppo.critic_warmup_ev or it >= max(ppo.critic_warmup_max, ppo.critic_warmup)


def _save(ckpt_dir: Path, it: int, alg, env, samples: int, wall_s: float, imitation_samples: int = 0,
          actor_start: int | None = None) -> None:
    ck = {"alg": alg.save(), "iteration": it, "samples": samples, "wall_s": wall_s,
          "imitation_samples": imitation_samples, "actor_start": actor_start,
          "curriculum": None if env.curriculum is None else env.curriculum.state_dict(), "env_rng": env.rng.bit_generator.state,
          "torch_rng": torch.get_rng_state(),
          "env_gen": env.gen.get_state() if hasattr(env, "gen") else None}  # the device noise generator
    for path in (ckpt_dir / "latest.pt", ckpt_dir / f"model_{it + 1}.pt"):
        with atomic_path(path) as tmp:  # a kill mid-write leaves the previous latest intact (a retry resumes it)
            torch.save(ck, tmp)
    old = sorted(ckpt_dir.glob("model_*.pt"), key=lambda p: int(p.stem.split("_")[1]))[:-KEEP_CHECKPOINTS]
    for p in old:
        p.unlink()


def _truncate_metrics(path: Path, last_it: int) -> None:
    """Drop metric lines written after the checkpoint we resume from (they will be redone)."""
    if not path.exists():
        return
    keep = [ln for ln in path.read_text().splitlines() if ln and json.loads(ln)["iteration"] <= last_it]
    path.write_text("".join(ln + "\n" for ln in keep))


def export(alg, cfg: TrainConfig, dest: Path, env, iteration: int | None = None, samples: int | None = None,
           imitation_samples: int = 0) -> None:
    """TorchScript and ONNX of the deterministic actor (observation normalizer included), plus the
    metadata learn/controller.py needs to rebuild observations and map actions."""
    dest.mkdir(parents=True, exist_ok=True)
    policy = alg.get_policy()
    was_training = policy.training
    policy.eval()
    from spacecrawl.learn.policy_file import actor_weights, save_weights

    save_weights(dest / "policy.pt", actor_weights(alg.actor))
    onnx_model = policy.as_onnx(verbose=False).to("cpu").eval()
    try:
        torch.onnx.export(onnx_model, onnx_model.get_dummy_inputs(), str(dest / "policy.onnx"), export_params=True,
                          opset_version=18, input_names=onnx_model.input_names,
                          output_names=onnx_model.output_names, dynamo=False)
    except Exception as e:  # ONNX is a convenience for other runtimes; TorchScript is what we load
        print(f"warning: ONNX export failed: {e}")
    if was_training:
        policy.train()
    meta = {"obs_size": env.obs_size, "action_size": env.num_actions, "robot": env.desc.name,
            "joint_action_scale": cfg.env.joint_action_scale, "thrust_action_scale": cfg.env.thrust_action_scale,
            "body_action_scale": list(cfg.env.body_action_scale),
            "residual": cfg.env.residual, "preview_s": list(cfg.env.preview_s),
            "action_clip": ACTION_CLIP, "policy_hz": env.desc.policy_hz, "config": cfg.name,
            "targets": cfg.env.targets, "base_controller": "impedance" if cfg.env.residual else "nominal",
            "base": dataclasses.asdict(cfg.env.base), "nominal_gate": "base", "iteration": iteration,
            "samples": samples, "imitation_samples": imitation_samples,
            "ppo_samples": None if samples is None else samples - imitation_samples,
            "network": {"activation": cfg.policy.activation, "normalizer_eps": _normalizer_eps(alg.actor)}}
    (dest / "policy.json").write_text(json.dumps(meta, indent=1))


def _normalizer_eps(actor) -> float:
    from spacecrawl.learn.policy_file import NORMALIZER_EPS

    return float(getattr(getattr(actor, "obs_normalizer", None), "eps", NORMALIZER_EPS))


def plot_metrics(path: Path, png: Path) -> None:
    plot_rows([json.loads(ln) for ln in Path(path).read_text().splitlines() if ln], png)


def plot_rows(rows: list[dict], png: Path, validation: list[dict] | None = None) -> None:
    """The training curve of metrics.jsonl rows: reward and tracking errors against samples, and
    the held-out validation ratios (`spacecrawl validate` lines with their samples) if given."""
    plot_runs({"": rows}, png, validation)


def plot_runs(runs: dict[str, list[dict]], png: Path, validation: list[dict] | None = None) -> None:
    """The training curves of one or more runs (label -> metrics.jsonl rows), overlaid."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = {k: v for k, v in runs.items() if v}
    if not runs:
        return
    fig, ax = plt.subplots(1, 3 if validation else 2, figsize=(15 if validation else 10, 3.5))
    for label, rows in runs.items():
        s = np.array([r["samples"] for r in rows]) / 1e6
        pre = f"{label}: " if label else ""
        ax[0].plot(s, [r["step_reward"] for r in rows], label=label or None)
        ax[1].plot(s, [100 * r["track/body_err"] for r in rows], label=f"{pre}body")
        ax[1].plot(s, [100 * r["track/ee_err"] for r in rows], label=f"{pre}EE (mean of arms)")
    ax[0].set_xlabel("samples (M)")
    ax[0].set_ylabel("mean reward per step")
    if len(runs) > 1:
        ax[0].legend()
    ax[1].set_xlabel("samples (M)")
    ax[1].set_ylabel("tracking error (cm)")
    ax[1].legend(fontsize="small")
    if validation:
        v = sorted(validation, key=lambda r: r["samples"])
        s = np.array([r["samples"] for r in v]) / 1e6
        if any(r.get("base_controller") != "nominal" for r in v):  # a direct policy's base is the bare stance
            ax[2].plot(s, [np.mean(list(r["rl_over_base"].values())) for r in v], "o-", label="policy / its base")
        ax[2].plot(s, [np.mean(list(r["rl_over_impedance"].values())) for r in v], "s-", label="policy / impedance")
        ax[2].axhline(1.0, color="k", lw=0.8)
        ax[2].set_xlabel("samples (M)")
        ax[2].set_ylabel("mean tracking error ratio, held-out plans")
        ax[2].legend(fontsize="small")
    for label, rows in runs.items():  # the imitation rounds, then PPO: the boundary on every panel
        ppo = [r["samples"] for r in rows if r.get("phase") != "imitation"]
        if len(ppo) < len(rows) and ppo:
            edge = max(r["samples"] for r in rows if r.get("phase") == "imitation") / 1e6
            for a in ax:
                a.axvline(edge, color="0.5", ls="--", lw=0.8)
            ax[0].annotate(" imitation | PPO", (edge, 0.02), xycoords=("data", "axes fraction"), fontsize="small",
                           ha="center", color="0.4")
    rows = next(iter(runs.values()))
    if len(runs) == 1 and "curriculum/body_range" in rows[0]:  # synthetic crawls only (plan windows have none)
        s = np.array([r["samples"] for r in rows]) / 1e6
        ax2 = ax[1].twinx()
        ax2.plot(s, [r["curriculum/body_range"] for r in rows], "k:", lw=1)
        ax2.set_ylabel("body target range (m), dotted")
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
