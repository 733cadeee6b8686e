"""Copy a finished training run's policy into the package (learn/policy/), where
`spacecrawl track --controller rl` finds it without `--policy`, with what produced it beside it:
the resolved config, seed, samples, wall time, the main metrics per iteration (metrics.csv) and
the training curve.

    python -m spacecrawl.learn.ship RUN_DIR [--dest DEST] [--export DIR]
    python -m spacecrawl.learn.ship RUN_DIR[:EXPORT] RUN_DIR[:EXPORT] ... [--dest DEST]

--export ships another export of the run than RUN_DIR/export (e.g. a checkpoint picked by
`python -m spacecrawl.learn.validate`, exported with `spacecrawl train --export-only`); the record
(metrics.csv, training.json, curve.png) then stops at that export's iteration. Several runs ship
their ensemble (learn/ensemble.py: the mean of the members' actions); each member's record goes
to DEST/members/<run>/, and curve.png overlays the members' curves.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

from spacecrawl.errors import SpacecrawlError

DEFAULT_DEST = Path(__file__).resolve().parent / "policy"
RECORD_COLUMNS = ["iteration", "samples", "wall_s", "step_reward", "episode_return", "episode_body_err",
                  "episode_ee_err", "track/body_err", "track/ee_err", "action_std", "loss/value", "loss/surrogate",
                  "total_sps"]


def _check(run: Path, exp: Path) -> None:
    need = [exp / f for f in ("policy.pt", "policy.json")] + [run / "config.json", run / "metrics.jsonl"]
    missing = [str(p) for p in need if not p.is_file()]
    if missing:
        raise SpacecrawlError(f"not a finished training run (missing {', '.join(missing)})")


def _record(run: Path, exp: Path, dest: Path) -> tuple[dict, list[dict]]:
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
    plot_rows(rows, dest / "curve.png")
    lines = [",".join(RECORD_COLUMNS)] + [",".join("" if r.get(c) is None else f"{r[c]:.6g}" for c in RECORD_COLUMNS)
                                          for r in rows]
    (dest / "metrics.csv").write_text("\n".join(lines) + "\n")  # the curve's numbers (full log: RUN/metrics.jsonl)
    cfg = json.loads((run / "config.json").read_text())
    info = {"config": cfg["name"], "seed": cfg["seed"], "envs": cfg["envs"], "iterations": rows[-1]["iteration"] + 1,
            "samples": rows[-1]["samples"], "wall_s": round(rows[-1]["wall_s"], 1),
            "command": f"spacecrawl train --config {cfg['name']} --seed {cfg['seed']} --out {run}",
            "shipped_export": str(exp)}
    return info, rows


def _commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                              cwd=Path(__file__).parent).stdout.strip() or None
    except OSError:
        return None


def ship(run: str | Path, dest: str | Path = DEFAULT_DEST, export: str | Path | None = None) -> dict:
    run, dest = Path(run), Path(dest)
    exp = Path(export) if export else run / "export"
    _check(run, exp)
    dest.mkdir(parents=True, exist_ok=True)
    for f in ("policy.pt", "policy.onnx", "policy.json"):
        if (exp / f).is_file():
            shutil.copy2(exp / f, dest / f)
    info, _ = _record(run, exp, dest)
    info["commit_at_ship"] = _commit()
    (dest / "training.json").write_text(json.dumps(info, indent=1) + "\n")
    return info


def ship_ensemble(members: list[tuple[str | Path, str | Path | None]], dest: str | Path = DEFAULT_DEST) -> dict:
    """Ship the ensemble of (run, export or None for RUN/export) members."""
    from spacecrawl.learn.ensemble import build_ensemble
    from spacecrawl.learn.train import plot_runs

    pairs = [(Path(r), Path(e) if e else Path(r) / "export") for r, e in members]
    names = [r.name for r, _ in pairs]
    if len(set(names)) != len(names):
        raise SpacecrawlError(f"ensemble members need distinct run folder names (got {', '.join(names)})")
    for run, exp in pairs:
        _check(run, exp)
    dest = Path(dest)
    build_ensemble([e for _, e in pairs], dest)
    if (dest / "members").is_dir():
        shutil.rmtree(dest / "members")
    for f in ("config.json", "metrics.csv"):  # a single run's record from an earlier ship
        (dest / f).unlink(missing_ok=True)
    infos, curves = [], {}
    for (run, exp), name in zip(pairs, names):
        info, rows = _record(run, exp, dest / "members" / name)
        infos.append(info)
        curves[f"{name} (seed {info['seed']})"] = rows
    plot_runs(curves, dest / "curve.png")
    info = {"ensemble": infos, "samples": sum(i["samples"] for i in infos),
            "wall_s": round(sum(i["wall_s"] for i in infos), 1), "commit_at_ship": _commit()}
    (dest / "training.json").write_text(json.dumps(info, indent=1) + "\n")
    return info


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", nargs="+", help="RUN_DIR, or RUN_DIR:EXPORT_DIR; several ship their ensemble")
    ap.add_argument("--dest", default=str(DEFAULT_DEST))
    ap.add_argument("--export", default=None, help="export to ship (one run; default: RUN/export)")
    a = ap.parse_args(argv)
    try:
        members = [tuple(m.split(":", 1)) if ":" in m else (m, None) for m in a.runs]
        if len(members) == 1:
            run, exp = members[0]
            print(json.dumps(ship(run, a.dest, a.export or exp)))
        else:
            if a.export:
                raise SpacecrawlError("--export is for one run; give members as RUN_DIR:EXPORT_DIR")
            print(json.dumps(ship_ensemble(members, a.dest)))
    except SpacecrawlError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
