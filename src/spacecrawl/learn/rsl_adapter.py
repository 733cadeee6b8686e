"""The one place our config becomes rsl_rl's (pinned: rsl-rl-lib==5.5.1, whose schema has
`actor`/`critic` model dicts with a `distribution_cfg`, `obs_groups`, and `algorithm` with
`class_name`; earlier versions used `policy` with `ActorCritic`). Nothing else imports rsl_rl's
config conventions."""

from __future__ import annotations

import copy

import rsl_rl
import torch

from spacecrawl.errors import SpacecrawlError
from spacecrawl.learn.config import TrainConfig
from spacecrawl.learn.ppo import TrustRegionPPO, action_groups

RSL_RL_VERSION = "5.5.1"


def check_version() -> None:
    from importlib.metadata import version

    v = version("rsl-rl-lib")
    if v != RSL_RL_VERSION:
        raise SpacecrawlError(f"rsl-rl-lib {v} is installed; spacecrawl's adapter is written for {RSL_RL_VERSION} "
                              f"(pip install rsl-rl-lib=={RSL_RL_VERSION})")


def rsl_config(cfg: TrainConfig) -> dict:
    """The runner-level dict that `PPO.construct_algorithm` reads (a fresh copy every call:
    rsl_rl writes into it)."""
    pol, ppo = cfg.policy, cfg.ppo
    dist = {"class_name": "GaussianDistribution", "init_std": pol.init_std, "std_type": "scalar"}
    return copy.deepcopy({
        "num_steps_per_env": cfg.steps_per_env,
        "obs_groups": {"actor": ["policy"], "critic": ["critic"]},  # asymmetric critic (privileged state)
        "actor": {"class_name": "MLPModel", "hidden_dims": list(pol.actor_hidden), "activation": pol.activation,
                  "obs_normalization": pol.obs_normalization, "distribution_cfg": dist},
        "critic": {"class_name": "MLPModel", "hidden_dims": list(pol.critic_hidden), "activation": pol.activation,
                   "obs_normalization": pol.obs_normalization},
        "algorithm": {"class_name": TrustRegionPPO, "num_learning_epochs": ppo.epochs, "num_mini_batches": ppo.mini_batches,
                      "clip_param": ppo.clip, "gamma": ppo.gamma, "lam": ppo.lam,
                      "value_loss_coef": ppo.value_loss_coef, "entropy_coef": ppo.entropy,
                      "learning_rate": ppo.learning_rate, "max_grad_norm": ppo.max_grad_norm,
                      "use_clipped_value_loss": ppo.clipped_value_loss, "schedule": ppo.schedule, "desired_kl": ppo.desired_kl,
                      "rnd_cfg": None, "symmetry_cfg": None},
        "multi_gpu": None,
    })


def build_ppo(env, cfg: TrainConfig, device: str = "cpu") -> TrustRegionPPO:
    check_version()
    rcfg = rsl_config(cfg)
    if cfg.ppo.symmetry:
        from spacecrawl.learn.symmetry import augmentation

        if any(cfg.env.body_action_scale):
            raise SpacecrawlError("ppo.symmetry has no mirror for the body action yet: "
                                  "set env.body_action_scale = [0.0, 0.0]")

        rcfg["algorithm"]["symmetry_cfg"] = {
            "data_augmentation_func": augmentation(env.desc, len(cfg.env.preview_s)),
            "use_data_augmentation": True, "use_mirror_loss": False, "mirror_loss_coeff": 0.0}
    alg = TrustRegionPPO.construct_algorithm(env.get_observations(), env, rcfg, device)
    # Small actor outputs at the start: with residual actions the untrained policy then acts as the
    # IK reference plus exploration noise, instead of a random offset PPO must first unlearn.
    head = [m for m in alg.actor.mlp.modules() if isinstance(m, torch.nn.Linear)][-1]
    with torch.no_grad():
        head.weight.mul_(cfg.policy.output_gain)
        head.bias.zero_()
    pol, ppo = cfg.policy, cfg.ppo
    groups = action_groups(env.n_dof, env.num_actions)
    with torch.no_grad():  # per-group exploration std
        std = alg.actor.distribution.std_param
        for name, value in (("thrust", pol.init_std_thrust), ("body", pol.init_std_body)):
            if value > 0 and name in groups:
                std[groups[name]] = value
    alg.configure(actor_lr=ppo.actor_learning_rate or ppo.learning_rate,
                  critic_lr=ppo.critic_learning_rate or ppo.learning_rate, lr_bounds=(ppo.lr_min, ppo.lr_max),
                  kl_stop=ppo.kl_stop, groups=groups, anchor_weight=ppo.anchor_weight, anchor_decay=ppo.anchor_decay,
                  freeze_actor_normalizer=ppo.freeze_normalizer and cfg.imitation.rounds > 0)
    return alg


__all__ = ["build_ppo", "rsl_config", "check_version", "rsl_rl"]
