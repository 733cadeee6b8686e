"""The exported policy is data: plain tensors read with weights_only=True, rebuilt into the same
network; a file that carries code is refused with one line, and nothing runs."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("rsl_rl")

from spacecrawl.errors import SpacecrawlError  # noqa: E402
from spacecrawl.learn.controller import SHIPPED_PAPER_POLICY, SHIPPED_POLICY, load_policy  # noqa: E402
from spacecrawl.learn.policy_file import PolicyNet, actor_weights, load_net, save_weights  # noqa: E402

DATA = Path(__file__).resolve().parents[1] / "data"


class _Payload:
    """Unpickling this runs a command (the attack weights_only=False allows)."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def test_exported_net_equals_the_trained_actor():
    """The rebuilt network gives the rsl_rl actor's deterministic action, normalizer included."""
    from tensordict import TensorDict
    from rsl_rl.models import MLPModel

    obs = TensorDict({"policy": torch.randn(64, 7)}, batch_size=[64])
    actor = MLPModel(obs, {"actor": ["policy"]}, "actor", 3, hidden_dims=[16, 16], activation="elu",
                     obs_normalization=True, distribution_cfg={"class_name": "GaussianDistribution", "init_std": 0.5})
    actor.train()
    actor.update_normalization(TensorDict({"policy": 3.0 + 2.0 * torch.randn(512, 7)}, batch_size=[512]))
    actor.eval()
    net = PolicyNet(actor_weights(actor), "elu")
    with torch.no_grad():
        assert torch.allclose(net(obs["policy"]), actor(obs), atol=1e-6)
        assert not torch.allclose(net.mean, torch.zeros_like(net.mean))  # the normalizer took part


def test_shipped_policies_load_as_weights():
    for d in (SHIPPED_POLICY, SHIPPED_PAPER_POLICY):
        meta, net = load_policy(d)
        assert isinstance(net, PolicyNet)
        assert net(torch.zeros(2, meta["obs_size"])).shape == (2, meta["action_size"])


def test_pickled_code_is_refused_and_never_runs(tmp_path):
    marker = tmp_path / "ran"
    torch.save({"mlp.0.weight": _Payload(marker)}, tmp_path / "policy.pt")
    with pytest.raises(SpacecrawlError, match="not a policy weights file"):
        load_net(tmp_path / "policy.pt", None)
    assert not marker.exists()


@pytest.mark.slow
def test_cli_refuses_a_code_carrying_policy_in_one_line(tmp_path):
    """`track --policy` on a pickle with a payload: exit 1, one line, the payload did not run."""
    marker = tmp_path / "ran"
    pol = tmp_path / "pol"
    pol.mkdir()
    torch.save({"mlp.0.weight": _Payload(marker)}, pol / "policy.pt")
    meta = json.loads((SHIPPED_POLICY / "policy.json").read_text())
    (pol / "policy.json").write_text(json.dumps(meta))
    r = subprocess.run([sys.executable, "-m", "spacecrawl", "track", str(DATA / "case1-x"), "--controller", "rl",
                        "--policy", str(pol), "--out", str(tmp_path / "run")], capture_output=True, text=True)
    assert r.returncode == 1, r.stderr
    lines = [ln for ln in r.stderr.strip().splitlines() if ln]
    assert len(lines) == 1 and "not a policy weights file" in lines[0], r.stderr
    assert "Traceback" not in r.stderr and not marker.exists()


def test_torchscript_archive_is_refused(tmp_path):
    scripted = torch.jit.script(torch.nn.Linear(3, 2))
    scripted.save(str(tmp_path / "policy.pt"))
    with pytest.raises(SpacecrawlError, match="TorchScript"):
        load_net(tmp_path / "policy.pt", None)


def test_weights_round_trip(tmp_path):
    w = {"mlp.0.weight": torch.randn(4, 3), "mlp.0.bias": torch.randn(4), "mlp.2.weight": torch.randn(2, 4),
         "mlp.2.bias": torch.randn(2)}
    save_weights(tmp_path / "p.pt", w)
    net = load_net(tmp_path / "p.pt", {"activation": "tanh"})
    x = torch.randn(5, 3)
    assert torch.allclose(net(x), torch.tanh(x @ w["mlp.0.weight"].T + w["mlp.0.bias"]) @ w["mlp.2.weight"].T
                          + w["mlp.2.bias"])
