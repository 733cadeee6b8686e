"""Malformed plan files and bad --out paths: one-line errors and a non-zero exit on every CLI path,
before any work, and nothing already written is lost. `track` refuses plans the planner marked
failed or that stop before their duration, unless --force."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from spacecrawl.cli import main

DATA = Path(__file__).parents[1] / "data" / "case1-x"


def _copy(tmp_path: Path) -> Path:
    d = tmp_path / "plan"
    shutil.copytree(DATA, d)
    return d


def _one_line_error(capsys, rc: int) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0
    assert len(err) == 1 and err[0].startswith("spacecrawl: error:"), err
    return err[0]


def _rewrite(d: Path, **changes) -> None:
    with np.load(d / "plan.npz") as z:
        arrays = {k: z[k] for k in z.files}
    arrays.update(changes)
    np.savez_compressed(d / "plan.npz", **arrays)


@pytest.mark.parametrize("command", ["check", "track"])
@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty-file", "short-array", "no-samples", "nan"])
def test_malformed_plan_is_one_line(tmp_path, capsys, command, damage):
    d = _copy(tmp_path)
    f = d / "plan.npz"
    if damage == "truncated":
        f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    elif damage == "garbage":
        f.write_bytes(b"\x00not a zip file" * 10)
    elif damage == "empty-file":
        f.write_bytes(b"")
    elif damage == "short-array":
        with np.load(f) as z:
            _rewrite(d, base_pos=z["base_pos"][:-5])
    elif damage == "no-samples":
        with np.load(f) as z:
            _rewrite(d, **{k: z[k][:0] for k in ("t", "base_pos", "base_euler", "base_vel", "base_acc", "base_omega",
                                                 "thrust_body", "thrusters", "ee_pos", "ee_force", "contact")})
    else:
        with np.load(f) as z:
            bad = z["ee_force"].copy()
            bad[10, 0, 2] = np.nan
            _rewrite(d, ee_force=bad)
    argv = ["check", str(d)] if command == "check" else ["track", str(d), "--out", str(tmp_path / "t"), "--no-plots"]
    line = _one_line_error(capsys, main(argv))
    assert "plan" in line
    assert not (tmp_path / "t").exists()  # nothing started


def test_corrupt_plan_json_is_one_line(tmp_path, capsys):
    d = _copy(tmp_path)
    (d / "plan.json").write_text("{ not json")
    assert "plan.json" in _one_line_error(capsys, main(["check", str(d)]))


def test_plan_out_onto_a_file_fails_before_solving(tmp_path, capsys, monkeypatch):
    import spacecrawl.planner.solve as solve_mod
    monkeypatch.setattr(solve_mod, "solve", lambda *a, **k: pytest.fail("solved before checking --out"))
    target = tmp_path / "existing.txt"
    target.write_text("keep me")
    line = _one_line_error(capsys, main(["plan", "case1-x", "--out", str(target), "--quiet"]))
    assert "existing file" in line
    assert target.read_text() == "keep me"


def test_track_out_onto_a_file_fails_and_keeps_it(tmp_path, capsys):
    target = tmp_path / "existing.txt"
    target.write_text("keep me")
    line = _one_line_error(capsys, main(["track", str(DATA), "--out", str(target), "--no-plots"]))
    assert "existing file" in line and target.read_text() == "keep me"


def _mark(d: Path, **summary) -> None:
    s = json.loads((d / "plan.json").read_text())
    s.update(summary)
    (d / "plan.json").write_text(json.dumps(s))


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["failed", "cut-short"])
def test_track_refuses_untrackable_plans_unless_forced(tmp_path, capsys, kind):
    d = _copy(tmp_path)
    if kind == "failed":
        _mark(d, status="Maximum_Iterations_Exceeded")
        why = "Maximum_Iterations_Exceeded"
    else:
        with np.load(d / "plan.npz") as z:
            k = len(z["t"]) // 2
            _rewrite(d, **{n: z[n][:k] for n in ("t", "base_pos", "base_euler", "base_vel", "base_acc", "base_omega",
                                                 "thrust_body", "thrusters", "ee_pos", "ee_force", "contact")})
        why = "duration"
    out = tmp_path / "t"
    line = _one_line_error(capsys, main(["track", str(d), "--controller", "impedance", "--out", str(out), "--no-plots"]))
    assert why in line and "--force" in line and not out.exists()
    if kind == "cut-short":  # forcing it runs (the short plan is a few seconds)
        rc = main(["track", str(d), "--controller", "impedance", "--out", str(out), "--no-plots", "--force"])
        assert rc == 0 and "tracking anyway" in capsys.readouterr().out
        assert (out / "tracking.json").is_file()
