"""Bad input gets a one-line error and a non-zero exit, through spacecrawl.cli.main."""

from __future__ import annotations

from pathlib import Path

import pytest

from spacecrawl.cli import main
from spacecrawl.config import config_dir

CASE = (config_dir() / "scenarios" / "case1-x.toml").read_text()


def _write(tmp_path: Path, text: str) -> str:
    p = tmp_path / "user.toml"
    p.write_text(text)
    return str(p)


@pytest.mark.parametrize("edit, expect", [
    (("duration = 20.0", "duration = 0.0"), "duration"),
    (("duration = 20.0", "duration = -3.0"), "duration"),
    (("base_pos = [0.0, 0.0, 0.65]", "base_pos = [nan, 0.0, 0.65]"), "start.base_pos"),
    (("base_pos = [1.2, 0.0, 0.65]", "base_pos = [1.2, 0.0, -0.2]"), "below the surface"),
    (("duration = 20.0", "duration = 3.0"), "too short"),
    (("contacts = 4 ", "contacts = 40 "), "too short"),
    (("clearance = 0.05", "clearence = 0.05"), "clearence"),
    (("polys_per_phase = 3", "polys_per_phase = 9"), "polys_per_phase"),
])
def test_bad_scenario(tmp_path, capsys, edit, expect):
    old, new = edit
    assert old in CASE
    path = _write(tmp_path, CASE.replace(old, new, 1))
    rc = main(["plan", path, "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc != 0
    assert len(err.splitlines()) == 1 and err.startswith("spacecrawl: error:"), err
    assert expect in err


def test_unknown_scenario(tmp_path, capsys):
    assert main(["plan", "no-such-case", "--out", str(tmp_path)]) == 1
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "unknown scenario" in err


def test_bad_polys_flag(tmp_path, capsys):
    assert main(["plan", "case1-x", "--polys-per-phase", "7", "--out", str(tmp_path)]) == 1
    assert "polys per phase" in capsys.readouterr().err


def test_missing_plan(tmp_path, capsys):
    assert main(["check", str(tmp_path / "nothing")]) == 1
    assert "no plan" in capsys.readouterr().err


@pytest.mark.slow
def test_ipopt_failure_is_one_line(tmp_path, capsys):
    """An IPOPT failure names its status and the worst violated constraint, exit 1, no traceback."""
    text = (CASE.replace("duration = 20.0", "duration = 8.0").replace("base_pos = [1.2, 0.0, 0.65]", "base_pos = [0.15, 0.0, 0.65]")
            .replace("contacts = 4 ", "contacts = 2 ").replace("lead_in = 1.5", "lead_in = 1.0")
            .replace("lead_out = 1.5", "lead_out = 1.0").replace("segments = 6", "segments = 2")
            .replace("max_iter = 500", "max_iter = 2"))
    rc = main(["plan", _write(tmp_path, text), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 1
    assert len(err.splitlines()) == 1, err
    assert "Maximum_Iterations_Exceeded" in err and "worst violated constraint" in err
    assert (tmp_path / "out" / "plan.json").is_file()
