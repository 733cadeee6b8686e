"""[solver] linear_solver / hsllib and [solver.ipopt]: options reach IPOPT, and whatever IPOPT
refuses (an unknown option or value, a linear solver whose library does not load) is a one-line
error with a non-zero exit, not a traceback."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from spacecrawl.cli import main
from spacecrawl.config import config_dir
from spacecrawl.errors import ConfigError
from spacecrawl.planner.scenario import parse_scenario
from spacecrawl.planner.solve import ipopt_options, solve
from test_planner_common import small_scenario

CASE = (config_dir() / "scenarios" / "case1-x.toml").read_text()
# a short crawl that solves in a few seconds (as in test_planner_cli.py)
SMALL = (CASE.replace("duration = 20.0", "duration = 8.0").replace("base_pos = [1.2, 0.0, 0.65]", "base_pos = [0.15, 0.0, 0.65]")
         .replace("contacts = 4 ", "contacts = 2 ").replace("lead_in = 1.5", "lead_in = 1.0")
         .replace("lead_out = 1.5", "lead_out = 1.0").replace("segments = 6", "segments = 2"))
BASE = {"duration": 10.0, "start": {"base_pos": [0, 0, 0.65]}, "goal": {"base_pos": [0.1, 0, 0.65]}}


def _plan(tmp_path: Path, text: str, capsys) -> tuple[int, str]:
    """`spacecrawl plan` on the scenario `text`: (exit code, stderr)."""
    path = tmp_path / "user.toml"
    path.write_text(text)
    rc = main(["plan", str(path), "--out", str(tmp_path / "out"), "--quiet"])
    return rc, capsys.readouterr().err.strip()


def _one_line(err: str) -> None:
    assert len(err.splitlines()) == 1 and err.startswith("spacecrawl: error:"), err


def test_options_reach_ipopt():
    data = {**BASE, "solver": {"linear_solver": "ma57", "ipopt": {"mu_strategy": "adaptive", "max_soc": 2,
                                                                 "mehrotra_algorithm": True}}}
    opts = ipopt_options(parse_scenario(data), True)
    assert opts["ipopt.linear_solver"] == "ma57"
    assert opts["ipopt.mu_strategy"] == "adaptive" and opts["ipopt.max_soc"] == 2
    assert opts["ipopt.mehrotra_algorithm"] == "yes"
    assert "ipopt.hsllib" not in opts  # IPOPT's own default search unless one is named
    assert ipopt_options(parse_scenario(BASE), False)["ipopt.linear_solver"] == "mumps"


@pytest.mark.slow
def test_extra_option_changes_the_solve():
    """An option from [solver.ipopt] is applied to the solve: adaptive mu takes another path."""
    base = solve(small_scenario())
    sc = small_scenario()
    adaptive = solve(dataclasses.replace(sc, solver=dataclasses.replace(sc.solver, ipopt=(("mu_strategy", "adaptive"),))))
    assert base.success and adaptive.success
    assert adaptive.iterations != base.iterations
    assert adaptive.cost == pytest.approx(base.cost, rel=1e-2)


def test_own_key_is_refused():
    with pytest.raises(ConfigError, match="solver.tol"):
        parse_scenario({**BASE, "solver": {"ipopt": {"tol": 1e-8}}})


def test_missing_hsllib_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="solver.hsllib"):
        parse_scenario({**BASE, "solver": {"linear_solver": "ma27", "hsllib": str(tmp_path / "libnothing.so")}})


@pytest.mark.parametrize("solver_toml, expect", [
    ('[solver.ipopt]\nno_such_option = 3\n', "no_such_option"),
    ('[solver.ipopt]\nmu_strategy = "bogus"\n', "Invalid options"),
])
def test_refused_option_is_one_line(tmp_path, capsys, solver_toml, expect):
    rc, err = _plan(tmp_path, SMALL + "\n" + solver_toml, capsys)  # a sub-table goes after the [solver] keys
    assert rc == 1
    _one_line(err)
    assert "IPOPT rejected" in err and expect in err


def test_unloadable_linear_solver_is_one_line(tmp_path, capsys):
    """An HSL solver whose library is not one (here: a text file) stops with the reason."""
    fake = tmp_path / "libfakehsl.so"
    fake.write_text("not a library")
    assert "[solver]\n" in SMALL
    rc, err = _plan(tmp_path, SMALL.replace("[solver]\n", f'[solver]\nlinear_solver = "ma27"\nhsllib = "{fake}"\n', 1), capsys)
    assert rc == 1
    _one_line(err)
    assert "could not set up the linear solver" in err and "ma27" in err


def test_hsllib_from_the_environment_only_for_hsl_solvers(tmp_path, monkeypatch):
    lib = tmp_path / "libcoinhsl.so"
    lib.write_text("")
    monkeypatch.setenv("SPACECRAWL_HSLLIB", str(lib))
    assert parse_scenario({**BASE, "solver": {"linear_solver": "ma57"}}).solver.hsllib == str(lib)
    assert parse_scenario(BASE).solver.hsllib == ""  # MUMPS: the variable is not read
    monkeypatch.setenv("SPACECRAWL_HSLLIB", str(tmp_path / "gone.so"))
    assert parse_scenario(BASE).solver.hsllib == ""
    with pytest.raises(ConfigError, match="SPACECRAWL_HSLLIB"):
        parse_scenario({**BASE, "solver": {"linear_solver": "ma27"}})
