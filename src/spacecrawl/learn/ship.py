"""Copy a finished training run's policy into the package (learn/policy/), where
`spacecrawl track --controller rl` finds it without `--policy`, with what produced it beside it:
the resolved config, seed, samples, wall time, the main metrics per iteration (metrics.csv) and
the training curve (samples on the x axis; reward and tracking errors on the y axes; with
--validation, also the held-out ratios the checkpoint was picked on).

    spacecrawl ship RUN_DIR [--export DIR] [--validation FILE] [--dest DEST]

--export ships another export of the run than RUN_DIR/export (a checkpoint picked on held-out
plans with `spacecrawl validate`, exported with `spacecrawl train --export-only --checkpoint`);
the record (metrics.csv, training.json, curve.png) then stops at that export's iteration.
--validation is the JSON-lines file `spacecrawl validate --out` wrote for the run's checkpoints.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np

from spacecrawl.errors import SpacecrawlError

DEFAULT_DEST = Path(__file__).resolve().parent / "policy"
RECORD_COLUMNS = ["iteration", "samples", "wall_s", "step_reward", "episode_return", "episode_body_err",
                  "episode_ee_err", "track/body_err", "track/ee_err", "action_std", "loss/value", "loss/surrogate",
                  "ppo/kl", "ppo/clip_fraction", "ppo/explained_variance", "ppo/gradient_cosine", "total_sps"]


def _check(run: Path, exp: Path) -> None:
    need = [exp / f for f in ("policy.pt", "policy.json")] + [run / "config.json", run / "metrics.jsonl"]
    missing = [str(p) for p in need if not p.is_file()]
    if missing:
        raise SpacecrawlError(f"not a finished training run (missing {', '.join(missing)})")


def _validation(path: str | Path) -> list[dict]:
    p = Path(path)
    if not p.is_file():
        raise SpacecrawlError(f"validation file not found: {p}")
    try:
        rows = [json.loads(s) for s in p.read_text().splitlines() if s.strip()]
        for r in rows:
            meta = json.loads((Path(r["policy"]) / "policy.json").read_text()) if Path(r["policy"]).is_dir() else {}
            r.setdefault("samples", meta.get("samples"))
            r.setdefault("base_controller", meta.get("base_controller"))
            float(np.mean(list(r["rl_over_base"].values())))
    except (ValueError, KeyError, TypeError, OSError) as e:
        raise SpacecrawlError(f"{p} is not `spacecrawl validate --out` output ({e})")
    return [r for r in rows if r.get("samples") is not None]


def _record(run: Path, exp: Path, dest: Path, validation: list[dict] | None = None) -> tuple[dict, list[dict]]:
    """config.json, metrics.csv and curve.png of `run` up to the export `exp`, into dest; returns
    the run's training.json entry and its metrics rows."""
    from spacecrawl.learn.train import plot_rows

    dest.mkdir(parents=True, exist_ok=True)
    shutil.copy2(run / "config.json", dest / "config.json")
    rows = [json.loads(s) for s in (run / "metrics.jsonl").read_text().splitlines() if s]
    upto = json.loads((exp / "policy.json").read_text()).get("samples")
    if upto is not None:  # the record of the exported checkpoint, not of the whole run
        rows = [r for r in rows if r["samples"] <= upto]
    if not rows:
        raise SpacecrawlError(f"{run / 'metrics.jsonl'} has no iteration up to the export's {upto} samples")
    plot_rows(rows, dest / "curve.png", validation)
    lines = [",".join(RECORD_COLUMNS)] + [",".join("" if r.get(c) is None else f"{r[c]:.6g}" for c in RECORD_COLUMNS)
                                          for r in rows]
    (dest / "metrics.csv").write_text("\n".join(lines) + "\n")  # the curve's numbers (full log: RUN/metrics.jsonl)
    cfg = json.loads((run / "config.json").read_text())
    info = {"config": cfg["name"], "seed": cfg["seed"], "envs": cfg["envs"], "iterations": rows[-1]["iteration"] + 1,
            "samples": rows[-1]["samples"], "wall_s": round(rows[-1]["wall_s"], 1),
            "command": _command(cfg, run),
            "shipped_export": str(exp)}
    return info, rows


def _command(cfg: dict, run: Path) -> str:
    """The train command that reproduces the run: the library and the threads are in it, since a
    run on another library, or with other threads, is another run."""
    cmd = f"spacecrawl train --config {cfg['name']} --out {run} --seed {cfg['seed']}"
    library = cfg.get("env", {}).get("library", {}).get("directory")
    if library:
        cmd += f" --library {library}"
    if cfg.get("n_threads"):
        cmd += f" --threads {cfg['n_threads']}"
    return cmd


def _commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).parent).stdout.strip() or None
    except OSError:
        return None


def ship(run: str | Path, dest: str | Path = DEFAULT_DEST, export: str | Path | None = None,
         validation: str | Path | None = None) -> dict:
    run, dest = Path(run), Path(dest)
    exp = Path(export) if export else run / "export"
    _check(run, exp)
    val = _validation(validation) if validation else None
    dest.mkdir(parents=True, exist_ok=True)
    if (dest / "members").is_dir():  # an ensemble shipped before (sessions 5-6)
        shutil.rmtree(dest / "members")
    for f in ("policy.pt", "policy.onnx", "policy.json"):
        if (exp / f).is_file():
            shutil.copy2(exp / f, dest / f)
    info, _ = _record(run, exp, dest, val)
    if val is not None:
        shutil.copy2(validation, dest / "validation.jsonl")
    info["commit_at_ship"] = _commit()
    (dest / "training.json").write_text(json.dumps(info, indent=1) + "\n")
    return info


def register(sub) -> None:
    p = sub.add_parser("ship", help="copy a training run's policy and its record into the package",
                       description=__doc__.splitlines()[0])
    p.add_argument("run", type=Path, metavar="RUN_DIR")
    p.add_argument("--export", type=Path, help="the export to ship (default RUN_DIR/export)")
    p.add_argument("--validation", type=Path, help="`spacecrawl validate --out` lines of the run's checkpoints")
    p.add_argument("--dest", type=Path, default=DEFAULT_DEST, help="default: the package's learn/policy/")
    p.set_defaults(func=lambda a: print(json.dumps(ship(a.run, a.dest, a.export, a.validation))) or 0)
