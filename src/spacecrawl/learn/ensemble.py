"""An ensemble of exported policies: the action is the mean of the members' actions.

    python -m spacecrawl.learn.ensemble DEST EXPORT [EXPORT ...]

Why: on the library plans, what the cpu runs' networks add to their base is a mean gain of about
1 % under a per-(plan, body) scatter of 4-5 % that differs from run to run and checkpoint to
checkpoint (`python -m spacecrawl.learn.validate`; configs/training/cpu.toml header). The
scatter is what decides whether every body beats a baseline. Averaging the outputs of
independently trained runs (different seeds, hence different initial weights: their parameters
cannot be averaged) keeps what they share and shrinks what they do not, by about 1/sqrt(members)
where the members' deviations are independent.

DEST gets policy.pt (TorchScript: observation -> action, each member's normalizer inside),
policy.onnx when the exporter manages it, and policy.json: the members' common metadata (they must
agree on observation, action and base controller), with `ensemble` listing the members and
`samples` their sum. learn/controller.py loads it as any other export.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from spacecrawl.errors import SpacecrawlError

# policy.json keys that describe one training run, not the policy's interface
RUN_KEYS = ("iteration", "samples", "config", "ensemble")


def _module():
    import torch

    class PolicyEnsemble(torch.nn.Module):
        def __init__(self, members: list):
            super().__init__()
            self.members = torch.nn.ModuleList(members)

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            out = [m(obs) for m in self.members]
            return torch.stack(out).mean(0)

    return PolicyEnsemble


def build_ensemble(members: list[str | Path], dest: str | Path) -> dict:
    """Write the ensemble of the exports `members` (directories with policy.pt and policy.json) to
    dest; returns its policy.json."""
    import torch

    from spacecrawl.learn.controller import resolve_policy

    if len(members) < 2:
        raise SpacecrawlError("an ensemble needs at least two exported policies")
    paths = [resolve_policy(m) for m in members]
    metas = [json.loads(meta.read_text()) for _, meta in paths]
    common = {k: v for k, v in metas[0].items() if k not in RUN_KEYS}
    for m, (_, meta) in zip(metas[1:], paths[1:]):
        other = {k: v for k, v in m.items() if k not in RUN_KEYS}
        if other != common:
            diff = sorted(k for k in set(common) | set(other) if common.get(k) != other.get(k))
            raise SpacecrawlError(f"{meta.parent} does not match {paths[0][1].parent} ({', '.join(diff)}): "
                                  "members must share observation, action and base")
    nets = [torch.jit.load(str(p), map_location="cpu").eval() for p, _ in paths]
    ens = torch.jit.script(_module()(nets))
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    ens.save(str(dest / "policy.pt"))
    try:  # ONNX is a convenience for other runtimes; TorchScript is what spacecrawl loads
        dummy = torch.zeros(1, common["obs_size"])
        torch.onnx.export(ens, (dummy,), str(dest / "policy.onnx"), input_names=["obs"], output_names=["actions"],
                          opset_version=18, dynamo=False)
    except Exception as e:  # noqa: BLE001
        print(f"warning: ONNX export of the ensemble failed: {e}", file=sys.stderr)
    meta = {**common, "config": "ensemble", "iteration": None,
            "samples": sum(int(m.get("samples") or 0) for m in metas),
            "ensemble": [{"export": str(Path(meta).parent), "config": m.get("config"), "iteration": m.get("iteration"),
                          "samples": m.get("samples")} for (_, meta), m in zip(paths, metas)]}
    (dest / "policy.json").write_text(json.dumps(meta, indent=1))
    return meta


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dest")
    ap.add_argument("members", nargs="+", help="exported policies (directories with policy.pt and policy.json)")
    a = ap.parse_args(argv)
    try:
        meta = build_ensemble(a.members, a.dest)
    except SpacecrawlError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    print(json.dumps({"dest": a.dest, "members": len(meta["ensemble"]), "samples": meta["samples"]}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
