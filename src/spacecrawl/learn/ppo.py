"""PPO that stays in its trust region whatever the policy's exploration std, with the diagnostics
that show whether it does.

rsl_rl's PPO drives one Adam optimizer shared by actor and critic at one learning rate. Adam's
step size does not scale with the policy's std, so for an actor that explores with a small std
(a policy handed over by imitation) a learning rate that suits the critic moves the actor's mean
by many stds in one update. Here (`TrustRegionPPO`, rsl_rl's PPO with its update replaced):

- actor and critic have their own Adam optimizers and learning rates;
- the actor's learning rate follows the measured KL (rsl_rl's adaptive rule, actor only, with
  bounds from config that reach what a small std needs), and an update stops its actor steps once
  the KL of the mini-batch exceeds `kl_stop` times the target (a KL-bounded step, as CleanRL's
  `target_kl`); the critic trains every epoch;
- an optional anchor pulls the actor's mean towards a frozen copy of the actor it was handed
  (kickstarting, Schmitt et al. 2018; DAPG's behaviour-cloning term, Rajeswaran et al. 2018),
  in units of the exploration std: weight * mean over samples of |mu - mu_anchor|^2 / (2 sigma^2),
  the KL of the two Gaussians' means, with a weight that decays linearly to zero;
- the actor's observation normalizer can be frozen (after imitation its statistics are the
  ones the actor was fitted on; moving them moves every action);
- every update reports: the KL between the rollout policy and the updated one over the whole
  batch, the clip fraction of the step taken, the critic's explained variance on the rollout,
  the action std per action group, gradient norms, and the cosine between the policy gradients
  of two halves of the batch (near 0: the gradient is noise).
"""

from __future__ import annotations

import copy
import math

import torch
import torch.nn as nn
from rsl_rl.algorithms import PPO


def action_groups(n_dof: int, n_actions: int) -> dict[str, slice]:
    """The action layout of learn/residual.py `compose`: joints, body thrust, body offset (if any)."""
    groups = {"joints": slice(0, n_dof), "thrust": slice(n_dof, n_dof + 3)}
    if n_actions > n_dof + 3:
        groups["body"] = slice(n_dof + 3, n_actions)
    return groups


def gaussian_kl(mu0: torch.Tensor, std0: torch.Tensor, mu1: torch.Tensor, std1: torch.Tensor) -> torch.Tensor:
    """(N,) KL(N(mu0, std0) || N(mu1, std1)) of diagonal Gaussians, summed over the action dims."""
    return (torch.log(std1 / std0) + (std0 ** 2 + (mu0 - mu1) ** 2) / (2.0 * std1 ** 2) - 0.5).sum(-1)


def gaussian_log_prob(a: torch.Tensor, mu: torch.Tensor, std: torch.Tensor) -> torch.Tensor:
    """(N,) log density of actions a under N(mu, std), summed over the action dims."""
    return (-((a - mu) ** 2) / (2.0 * std ** 2) - torch.log(std) - 0.5 * math.log(2.0 * math.pi)).sum(-1)


def clip_fraction(log_ratio: torch.Tensor, clip: float) -> float:
    """Share of samples whose probability ratio new/old lies outside [1 - clip, 1 + clip]."""
    return float(((torch.exp(log_ratio) - 1.0).abs() > clip).double().mean())


def explained_variance(values: torch.Tensor, returns: torch.Tensor) -> float:
    """1 - Var(returns - values) / Var(returns): 1 is a perfect critic, 0 predicts the mean only."""
    var = returns.double().var()
    return float(1.0 - (returns.double() - values.double()).var() / var) if var > 0 else float("nan")


def anchor_loss(mu: torch.Tensor, std: torch.Tensor, mu_anchor: torch.Tensor) -> torch.Tensor:
    """Mean over samples of |mu - mu_anchor|^2 / (2 std^2) summed over dims, std held fixed: the KL
    between the policy and the anchor at the policy's std, whose gradient moves mu to mu_anchor."""
    return (((mu - mu_anchor) ** 2) / (2.0 * std.detach() ** 2)).sum(-1).mean()


def _cosine(a: list[torch.Tensor], b: list[torch.Tensor]) -> float:
    va, vb = torch.cat([x.flatten() for x in a]), torch.cat([x.flatten() for x in b])
    den = float(va.norm() * vb.norm())
    return float(va @ vb) / den if den > 0 else float("nan")


class TrustRegionPPO(PPO):
    """rsl_rl's PPO (its rollout storage, GAE and models) with the update of the module docstring.
    Build it with `learn/rsl_adapter.py build_ppo`; the trust-region settings are attributes
    (`configure`), so that rsl_rl's constructor keeps its own signature."""

    def configure(self, *, actor_lr: float, critic_lr: float, lr_bounds: tuple[float, float], kl_stop: float,
                  groups: dict[str, slice], anchor_weight: float = 0.0, anchor_decay: int = 0,
                  freeze_actor_normalizer: bool = False) -> None:
        self.actor_lr, self.critic_lr = actor_lr, critic_lr
        self.lr_bounds, self.kl_stop, self.groups = lr_bounds, kl_stop, groups
        self.learning_rate = actor_lr  # what rsl_rl's schedule and our progress line read
        self.actor_optimizer = torch.optim.Adam(self.actor.parameters(), lr=actor_lr)
        self.critic_optimizer = torch.optim.Adam(self.critic.parameters(), lr=critic_lr)
        self.optimizer = None  # rsl_rl's shared optimizer is not used
        self.train_actor = True
        self.freeze_actor_normalizer = freeze_actor_normalizer
        self.anchor_weight0, self.anchor_decay = anchor_weight, anchor_decay
        self.anchor: nn.Module | None = None
        self.actor_updates = 0  # updates in which the actor stepped: the anchor's clock
        self._gen = torch.Generator(device=self.device).manual_seed(0)  # the gradient signal's halves

    # ------------------------------------------------------------------ anchor
    def set_anchor(self) -> None:
        """Freeze a copy of the actor as it is now (the imitation's result): the anchor's target."""
        self.anchor = copy.deepcopy(self._raw_actor).eval()
        for p in self.anchor.parameters():
            p.requires_grad_(False)
        self.actor_updates = 0

    @property
    def anchor_weight(self) -> float:
        if self.anchor is None or self.anchor_weight0 <= 0.0:
            return 0.0
        if self.anchor_decay <= 0:
            return self.anchor_weight0
        return self.anchor_weight0 * max(0.0, 1.0 - self.actor_updates / self.anchor_decay)

    # ------------------------------------------------------------------ update
    def _policy_params(self, obs) -> tuple[torch.Tensor, torch.Tensor]:
        """The actor's mean and std on obs (its distribution updated, nothing sampled: the global
        random stream stays the rollout's)."""
        self.actor.distribution.update(self.actor.mlp(self.actor.get_latent(obs)))
        mu, std = self.actor.output_distribution_params[:2]
        return mu, std.expand_as(mu)

    def _gradient_signal(self, obs, actions, advantages) -> float:
        """Cosine between the policy gradients (at the rollout policy) of two random halves of the batch."""
        n = len(actions)
        perm = torch.randperm(n, device=actions.device, generator=self._gen)
        grads = []
        params = list(self.actor.parameters())
        frozen = [p for p in params if not p.requires_grad]  # measured while the critic warms up too
        for p in frozen:
            p.requires_grad_(True)
        try:
            for half in (perm[: n // 2], perm[n // 2:]):
                mu, std = self._policy_params(obs[half])
                loss = -(advantages[half] * gaussian_log_prob(actions[half], mu, std)).mean()
                grads.append(torch.autograd.grad(loss, params, allow_unused=True))
        finally:
            for p in frozen:
                p.requires_grad_(False)
        grads = [[torch.zeros_like(p) if g is None else g for g, p in zip(gs, params)] for gs in grads]
        return _cosine(grads[0], grads[1])

    def update(self) -> dict[str, float]:  # noqa: C901 - one pass of PPO, top to bottom
        st = self.storage
        obs = st.observations.flatten(0, 1)
        actions = st.actions.flatten(0, 1)
        old_mu, old_std = (p.flatten(0, 1) for p in st.distribution_params[:2])
        old_std = old_std.expand_as(old_mu)
        old_logp = st.actions_log_prob.flatten(0, 1).squeeze(-1)
        advantages = st.advantages.flatten(0, 1).squeeze(-1)
        out: dict[str, float] = {"explained_variance": explained_variance(st.values.flatten(), st.returns.flatten())}
        train_actor = self.train_actor
        out["gradient_cosine"] = self._gradient_signal(obs, actions, advantages)

        value_losses, surrogates, anchors, entropies = [], [], [], []
        actor_norms, critic_norms, steps = [], [], 0
        w_anchor = self.anchor_weight if train_actor else 0.0
        start = [p.detach().clone() for p in self.actor.parameters()]
        stopped = not train_actor
        for batch in st.mini_batch_generator(self.num_mini_batches, self.num_learning_epochs):
            n_orig = batch.observations.batch_size[0]
            if self.symmetry:  # rsl_rl's mirror augmentation (learn/symmetry.py): the losses see both halves
                self.symmetry.augment_batch(batch, n_orig)
            values = self.critic(batch.observations)
            if self.use_clipped_value_loss:
                clipped = batch.values + (values - batch.values).clamp(-self.clip_param, self.clip_param)
                value_loss = torch.max((values - batch.returns).pow(2), (clipped - batch.returns).pow(2)).mean()
            else:
                value_loss = (batch.returns - values).pow(2).mean()
            self.critic_optimizer.zero_grad()
            (self.value_loss_coef * value_loss).backward()
            critic_norms.append(float(nn.utils.clip_grad_norm_(self.critic.parameters(), self.max_grad_norm)))
            self.critic_optimizer.step()
            value_losses.append(value_loss.item())
            if stopped:
                continue

            mu, std = self._policy_params(batch.observations)
            bmu, bstd = batch.old_distribution_params[:2]
            with torch.no_grad():  # the KL of the original samples (a mirror has no rollout policy)
                kl = float(gaussian_kl(bmu[:n_orig], bstd[:n_orig].expand_as(bmu[:n_orig]), mu[:n_orig],
                                       std[:n_orig]).mean())
            if self.schedule == "adaptive" and self.desired_kl is not None:
                if kl > 2.0 * self.desired_kl:
                    self.learning_rate = max(self.lr_bounds[0], self.learning_rate / 1.5)
                elif 0.0 < kl < self.desired_kl / 2.0:
                    self.learning_rate = min(self.lr_bounds[1], self.learning_rate * 1.5)
                for g in self.actor_optimizer.param_groups:
                    g["lr"] = self.learning_rate
            if self.kl_stop > 0 and self.desired_kl is not None and kl > self.kl_stop * self.desired_kl:
                stopped = True  # the trust region is used up: no more actor steps in this update
                continue
            logp = gaussian_log_prob(batch.actions, mu, std)
            ratio = torch.exp(logp - batch.old_actions_log_prob.squeeze(-1))
            adv = batch.advantages.squeeze(-1)
            surrogate = torch.max(-adv * ratio, -adv * ratio.clamp(1.0 - self.clip_param, 1.0 + self.clip_param)).mean()
            entropy = self.actor.output_entropy.mean()
            loss = surrogate - self.entropy_coef * entropy
            if w_anchor > 0.0:
                with torch.no_grad():
                    mu_anchor = self.anchor(batch.observations)
                a_loss = anchor_loss(mu, std, mu_anchor)
                loss = loss + w_anchor * a_loss
                anchors.append(a_loss.item())
            self.actor_optimizer.zero_grad()
            loss.backward()
            actor_norms.append(float(nn.utils.clip_grad_norm_(self.actor.parameters(), self.max_grad_norm)))
            before = [p.detach().clone() for p in self.actor.parameters()]
            self.actor_optimizer.step()
            surrogates.append(surrogate.item())
            entropies.append(entropy.item())
            steps += 1

        # The step taken, on the whole batch: KL(rollout policy || updated policy) and clip fraction.
        # Past the bound (kl_stop * desired_kl), the last actor step is taken back: the KL checked
        # before each step cannot see what that step itself adds.
        bound = self.kl_stop * self.desired_kl if self.kl_stop > 0 and self.desired_kl else float("inf")

        def batch_kl(restore: list[torch.Tensor] | None = None) -> tuple[float, torch.Tensor, torch.Tensor]:
            if restore is not None:
                for p, b in zip(self.actor.parameters(), restore):
                    p.copy_(b)
            mu, std = self._policy_params(obs)
            return float(gaussian_kl(old_mu, old_std, mu, std).mean()), mu, std

        with torch.no_grad():
            kl_all, mu, std = batch_kl()
            out["rolled_back"] = 0.0
            if steps and kl_all > bound:
                # for small steps the KL grows with the square of the rate: aim the next at the target
                scale = min(1.0 / 1.5, math.sqrt(self.desired_kl / kl_all))
                self.learning_rate = max(self.lr_bounds[0], self.learning_rate * scale)
                for g in self.actor_optimizer.param_groups:
                    g["lr"] = self.learning_rate
                (kl_all, mu, std), steps, out["rolled_back"] = batch_kl(before), steps - 1, 1.0
                if kl_all > bound:  # the mini-batches' KL understated the batch's: no actor step at all
                    (kl_all, mu, std), steps, out["rolled_back"] = batch_kl(start), 0, 2.0
            out["kl"] = kl_all
            out["clip_fraction"] = clip_fraction(gaussian_log_prob(actions, mu, std) - old_logp, self.clip_param)
            for name, sl in self.groups.items():
                out[f"std/{name}"] = float(std[0, sl].mean())
        if not self.freeze_actor_normalizer:
            self.actor.update_normalization(obs)
        self.critic.update_normalization(obs)
        if train_actor:
            self.actor_updates += 1
        mean = lambda v: float(sum(v) / len(v)) if v else 0.0  # noqa: E731
        out.update({"value": mean(value_losses), "surrogate": mean(surrogates), "entropy": mean(entropies),
                    "anchor": mean(anchors), "anchor_weight": w_anchor, "actor_steps": float(steps),
                    "actor_grad_norm": mean(actor_norms), "critic_grad_norm": mean(critic_norms),
                    "actor_lr": self.learning_rate if train_actor else 0.0, "critic_lr": self.critic_lr})
        st.clear()
        return out

    # ------------------------------------------------------------------ checkpoints
    def save(self) -> dict:
        return {"actor_state_dict": self._raw_actor.state_dict(), "critic_state_dict": self._raw_critic.state_dict(),
                "actor_optimizer_state_dict": self.actor_optimizer.state_dict(),
                "critic_optimizer_state_dict": self.critic_optimizer.state_dict(),
                "actor_lr": self.learning_rate, "actor_updates": self.actor_updates,
                "anchor_state_dict": None if self.anchor is None else self.anchor.state_dict()}

    def load(self, loaded_dict: dict, load_cfg: dict | None = None, strict: bool = True) -> bool:
        self._raw_actor.load_state_dict(loaded_dict["actor_state_dict"], strict=strict)
        self._raw_critic.load_state_dict(loaded_dict["critic_state_dict"], strict=strict)
        if "actor_optimizer_state_dict" in loaded_dict:  # absent in checkpoints of rsl_rl's own PPO
            self.actor_optimizer.load_state_dict(loaded_dict["actor_optimizer_state_dict"])
            self.critic_optimizer.load_state_dict(loaded_dict["critic_optimizer_state_dict"])
            self.learning_rate = float(loaded_dict["actor_lr"])
            for g in self.actor_optimizer.param_groups:
                g["lr"] = self.learning_rate
            for g in self.critic_optimizer.param_groups:
                g["lr"] = self.critic_lr
            self.actor_updates = int(loaded_dict.get("actor_updates", 0))
        if loaded_dict.get("anchor_state_dict") is not None:
            self.set_anchor()
            self.anchor.load_state_dict(loaded_dict["anchor_state_dict"])
            self.actor_updates = int(loaded_dict.get("actor_updates", 0))
        return True
