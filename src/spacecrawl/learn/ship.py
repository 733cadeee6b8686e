"""Copy a finished training run's policy into the package (learn/policy/), where
`spacecrawl track --controller rl` finds it without `--policy`, with what produced it beside it:
the resolved config, seed, samples, wall time, the main metrics per iteration (metrics.csv) and
the training curve.

    python -m spacecrawl.learn.ship RUN_DIR [DEST]
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from spacecrawl.errors import SpacecrawlError

DEFAULT_DEST = Path(__file__).resolve().parent / "policy"


def ship(run: str | Path, dest: str | Path = DEFAULT_DEST) -> dict:
    run, dest = Path(run), Path(dest)
    need = [run / "export" / f for f in ("policy.pt", "policy.json")] + [run / "config.json", run / "metrics.jsonl"]
    missing = [str(p) for p in need if not p.is_file()]
    if missing:
        raise SpacecrawlError(f"not a finished training run (missing {', '.join(missing)})")
    dest.mkdir(parents=True, exist_ok=True)
    for f in ("policy.pt", "policy.onnx", "policy.json"):
        if (run / "export" / f).is_file():
            shutil.copy2(run / "export" / f, dest / f)
    shutil.copy2(run / "config.json", dest / "config.json")
    if (run / "curve.png").is_file():
        shutil.copy2(run / "curve.png", dest / "curve.png")
    rows = [json.loads(s) for s in (run / "metrics.jsonl").read_text().splitlines() if s]
    cols = ["iteration", "samples", "wall_s", "step_reward", "episode_return", "episode_body_err", "episode_ee_err",
            "track/body_err", "track/ee_err", "action_std", "loss/value", "loss/surrogate", "total_sps"]
    lines = [",".join(cols)] + [",".join("" if r.get(c) is None else f"{r[c]:.6g}" for c in cols) for r in rows]
    (dest / "metrics.csv").write_text("\n".join(lines) + "\n")  # the curve's numbers (full log: RUN/metrics.jsonl)
    cfg = json.loads((run / "config.json").read_text())
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                cwd=Path(__file__).parent).stdout.strip() or None
    except OSError:
        commit = None
    info = {"config": cfg["name"], "seed": cfg["seed"], "envs": cfg["envs"], "iterations": rows[-1]["iteration"] + 1,
            "samples": rows[-1]["samples"], "wall_s": round(rows[-1]["wall_s"], 1), "commit_at_ship": commit,
            "command": f"spacecrawl train --config {cfg['name']} --out {run}"}
    (dest / "training.json").write_text(json.dumps(info, indent=1) + "\n")
    return info


if __name__ == "__main__":
    try:
        print(json.dumps(ship(*sys.argv[1:3])))
    except SpacecrawlError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(1)
