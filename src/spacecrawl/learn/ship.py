"""Copy a finished training run's policy into the package (learn/policy/), where
`spacecrawl track --controller rl` finds it without `--policy`, with what produced it beside it:
the resolved config, seed, samples, wall time, the main metrics per iteration (metrics.csv) and
the training curve.

    python -m spacecrawl.learn.ship RUN_DIR [DEST] [--export DIR]

--export ships another export of the run than RUN_DIR/export (e.g. a checkpoint picked by
`python -m spacecrawl.learn.validate`, exported with `spacecrawl train --export-only`); the record
(metrics.csv, training.json, curve.png) then stops at that export's iteration.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from spacecrawl.errors import SpacecrawlError

DEFAULT_DEST = Path(__file__).resolve().parent / "policy"


def ship(run: str | Path, dest: str | Path = DEFAULT_DEST, export: str | Path | None = None) -> dict:
    run, dest = Path(run), Path(dest)
    exp = Path(export) if export else run / "export"
    need = [exp / f for f in ("policy.pt", "policy.json")] + [run / "config.json", run / "metrics.jsonl"]
    missing = [str(p) for p in need if not p.is_file()]
    if missing:
        raise SpacecrawlError(f"not a finished training run (missing {', '.join(missing)})")
    dest.mkdir(parents=True, exist_ok=True)
    for f in ("policy.pt", "policy.onnx", "policy.json"):
        if (exp / f).is_file():
            shutil.copy2(exp / f, dest / f)
    shutil.copy2(run / "config.json", dest / "config.json")
    rows = [json.loads(s) for s in (run / "metrics.jsonl").read_text().splitlines() if s]
    upto = json.loads((exp / "policy.json").read_text()).get("samples")
    if upto is not None:  # the record of the exported checkpoint, not of the whole run
        rows = [r for r in rows if r["samples"] <= upto]
    if not rows:
        raise SpacecrawlError(f"{run / 'metrics.jsonl'} has no iteration up to the export's {upto} samples")
    from spacecrawl.learn.train import plot_rows

    plot_rows(rows, dest / "curve.png")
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
            "command": f"spacecrawl train --config {cfg['name']} --out {run}",
            "shipped_export": str(exp)}
    (dest / "training.json").write_text(json.dumps(info, indent=1) + "\n")
    return info


if __name__ == "__main__":
    try:
        import argparse

        ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
        ap.add_argument("run")
        ap.add_argument("dest", nargs="?", default=str(DEFAULT_DEST))
        ap.add_argument("--export", default=None, help="export to ship (default: RUN/export)")
        a = ap.parse_args()
        print(json.dumps(ship(a.run, a.dest, a.export)))
    except SpacecrawlError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(1)
