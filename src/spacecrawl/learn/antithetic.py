"""Antithetic paired rollouts: PPO with a low-variance advantage in a deterministic simulator.

Why: `learn.gradient_snr` showed that the cpu batch's policy gradient is noise (independent
batches nearly orthogonal). The exploration noise moves an EE by a fraction of a millimetre, while
the GAE advantage also carries the critic's error on returns that the plan window sets (spread
~5 per step against a per-step tracking reward of ~15). Both envs of a twin pair start from the
same plan window and perturbation and see the same sensor noise (learn/plan_env.py, `paired`), and
the second twin explores with the mirrored noise of the first (a = mu - (a' - mu')). MuJoCo is
deterministic, so the difference of the twins' GAE advantages cancels everything the two share
(the plan window, the critic's error, the randomization) and keeps the effect of the noise:

    A~(first) = (A(first) - A(second)) / 2,   A~(second) = -A~(first).

This is mirrored sampling (as in evolution strategies, e.g. Salimans et al. 2017), applied per
step: E[A(mu - e) e] = -E[A(mu + e) e], so the estimator stays unbiased for the policy gradient
while the shared part of the variance goes. The PPO update itself (ratio clip, epochs,
mini-batches, critic on each env's own returns) is rsl_rl's, unchanged.

Cost: a batch holds half as many distinct starts. `python -m spacecrawl.learn.gradient_snr`
measures what it buys (configs/training/cpu.toml records the numbers).
"""

from __future__ import annotations

import torch
from rsl_rl.algorithms import PPO


def pair_advantages(adv: torch.Tensor) -> torch.Tensor:
    """(T, N, 1) raw advantages of N/2 twin pairs (envs 2i, 2i+1) -> the antithetic advantages
    (half the twins' difference, opposite signs within a pair)."""
    if adv.shape[1] % 2:
        raise ValueError("antithetic pairs need an even number of environments")
    d = 0.5 * (adv[:, 0::2] - adv[:, 1::2])
    out = torch.empty_like(adv)
    out[:, 0::2], out[:, 1::2] = d, -d
    return out


class AntitheticPPO(PPO):
    """rsl_rl's PPO whose odd environments act with the mirrored exploration noise of their even
    twins and whose advantages are the twins' differences (module docstring).

    `noise_hold` > 1 holds each exploration draw (in units of the policy's std) for that many
    steps: per-step white noise moves a servoed EE by a fraction of a millimetre before the next
    draw undoes it, and the twins' difference then mostly carries the effects of earlier draws,
    which do not correlate with the present one. Held noise is coloured exploration as in
    Hollenstein et al. 2024 ("Colored noise in PPO"); log-probabilities stay per step."""

    def __init__(self, *args, noise_hold: int = 1, **kwargs):
        super().__init__(*args, **kwargs)
        if noise_hold < 1:
            raise ValueError("noise_hold must be >= 1")
        self.noise_hold = noise_hold
        self._draw: torch.Tensor | None = None
        self._steps = 0

    def act(self, obs):
        actions = super().act(obs)
        mean, std = self.transition.distribution_params[:2]
        if self._draw is None or self._steps % self.noise_hold == 0:
            self._draw = (actions[0::2] - mean[0::2]) / std[0::2]
        self._steps += 1
        actions[0::2] = mean[0::2] + std[0::2] * self._draw
        actions[1::2] = mean[1::2] - std[1::2] * self._draw
        # the log-probabilities of the mirrored actions, under the distribution act() just computed
        self.transition.actions_log_prob = self.actor.get_output_log_prob(actions).detach()
        self.transition.actions = actions
        return actions

    def compute_returns(self, obs) -> None:
        super().compute_returns(obs)
        st = self.storage
        adv = pair_advantages(st.returns - st.values)
        if not self.normalize_advantage_per_mini_batch:  # as PPO.compute_returns (the mean is 0 by construction)
            adv = adv / (adv.std() + 1e-8)
        st.advantages = adv
