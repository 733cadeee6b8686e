"""The exported policy file: the deterministic actor as plain tensors (`policy.pt`, read with
`torch.load(weights_only=True)`) plus the network's shape in `policy.json` ("network"). Loading
rebuilds the network here, so a policy file can never carry code.

The tensors are named as rsl_rl's actor names them: `obs_normalizer._mean`, `obs_normalizer._std`
(optional) and `mlp.<i>.weight` / `mlp.<i>.bias` for the Linear layers, an activation between
them.
"""

from __future__ import annotations

import pickle
import warnings
import zipfile
from pathlib import Path

import torch
from torch import nn

from spacecrawl.errors import SpacecrawlError

ACTIVATIONS = {"elu": nn.ELU, "relu": nn.ReLU, "tanh": nn.Tanh, "identity": nn.Identity}
NORMALIZER_EPS = 1e-2  # rsl_rl's EmpiricalNormalization default: (x - mean) / (std + eps)


class PolicyNet(nn.Module):
    """observation -> action: optional observation normalizer, then Linear layers with an
    activation between them."""

    def __init__(self, weights: dict[str, torch.Tensor], activation: str = "elu", eps: float = NORMALIZER_EPS):
        super().__init__()
        if activation not in ACTIVATIONS:
            raise SpacecrawlError(f"policy network: unknown activation {activation!r} (known: {', '.join(ACTIVATIONS)})")
        idx = sorted({int(k.split(".")[1]) for k in weights if k.startswith("mlp.")})
        if not idx:
            raise SpacecrawlError("policy network: no mlp.<i>.weight tensors in the policy file")
        layers: list[nn.Module] = []
        for j, i in enumerate(idx):
            w, b = weights[f"mlp.{i}.weight"], weights[f"mlp.{i}.bias"]
            lin = nn.Linear(w.shape[1], w.shape[0])
            with torch.no_grad():
                lin.weight.copy_(w)
                lin.bias.copy_(b)
            layers.append(lin)
            if j < len(idx) - 1:
                layers.append(ACTIVATIONS[activation]())
        self.mlp = nn.Sequential(*layers)
        n_in = layers[0].in_features
        mean = weights.get("obs_normalizer._mean", torch.zeros(1, n_in))
        std = weights.get("obs_normalizer._std")
        self.register_buffer("mean", mean.reshape(1, -1).float())
        self.register_buffer("denom", (torch.ones(1, n_in) if std is None else std.reshape(1, -1) + eps).float())
        self.obs_size, self.action_size = n_in, layers[-1].out_features

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.mlp((obs - self.mean) / self.denom)


def actor_weights(actor: nn.Module) -> dict[str, torch.Tensor]:
    """The tensors of an rsl_rl actor that the deterministic policy needs (its std is not)."""
    return {k: v.detach().cpu().clone() for k, v in actor.state_dict().items()
            if k.startswith("mlp.") or k in ("obs_normalizer._mean", "obs_normalizer._std")}


def save_weights(path: Path, weights: dict[str, torch.Tensor]) -> None:
    torch.save({k: v.contiguous() for k, v in weights.items()}, path)


def load_net(pt: Path, network: dict | None) -> PolicyNet:
    """The network of a policy file; one-line errors for a file that is not plain tensors."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # torch's note that it saw a TorchScript archive: refused below anyway
            weights = torch.load(pt, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, zipfile.BadZipFile, EOFError, AttributeError, ValueError) as e:
        why = "a TorchScript archive" if "TorchScript" in str(e) else "a pickle that is not plain tensors"
        raise SpacecrawlError(f"{pt} is not a policy weights file: it is {why}, and policy files that can "
                              "carry code are refused (re-export it: spacecrawl train --export-only)") from None
    if not isinstance(weights, dict) or not all(isinstance(v, torch.Tensor) for v in weights.values()):
        raise SpacecrawlError(f"{pt} is not a policy weights file: expected a dict of named tensors")
    net = network or {}
    return PolicyNet(weights, net.get("activation", "elu"), float(net.get("normalizer_eps", NORMALIZER_EPS))).eval()


def save_constant_policy(path: Path, action: torch.Tensor, obs_size: int) -> None:
    """A policy file whose network outputs `action` whatever it observes (zero weights, the
    action as bias): deployment tests and ablations."""
    a = action.reshape(-1).float()
    save_weights(path, {"mlp.0.weight": torch.zeros(a.numel(), obs_size), "mlp.0.bias": a})
