"""A planning scenario: robot, surface, duration, start and goal, gait, discretization, costs, solver.

Read strictly from a TOML file (unknown keys, NaN, T <= 0 are one-line ConfigErrors). Physical
consistency (goal below the surface, arms that cannot reach it, a duration too short for the gait)
is checked in `validate`, which needs the robot model.
Variants (--no-thrusters, --polys-per-phase, --contacts) are made by `with_changes`, which returns
a modified copy: a parsed scenario is never mutated.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spacecrawl.config import Section, load_toml, resolve_config
from spacecrawl.errors import ConfigError
from spacecrawl.surface import Surface, parse_surface


@dataclass(frozen=True)
class Costs:
    """Weights of the cost terms (paper eq. 9 plus optional extras), per second of the maneuver."""
    force: tuple[float, float, float] = (1e-2, 1e-2, 1e-2)  # sigma_i1..3 on f_i^x,y,z (1/N^2 s)
    base_vel: tuple[float, float, float] = (10.0, 10.0, 10.0)  # sigma_4..6 on body velocity
    thrust: float = 1e-3  # optional fuel term on |u|^2 (0 disables)
    base_rate: float = 1.0  # regularizer on Euler-angle rates (not in the paper; 0 disables)
    swing_vel: float = 0.1  # regularizer on EE swing velocity (not in the paper; 0 disables)
    force_rate: float = 0.1  # regularizer on contact-force rate (not in the paper; 0 disables)


@dataclass(frozen=True)
class Discretization:
    """How often each constraint is sampled: the one place these choices live."""
    dynamics_dt: float = 0.1  # body spline knot spacing = dynamics sample spacing (s), as TOWR
    box_dt: float = 0.1  # kinematic box sample spacing (s)
    thrust_dt: float = 0.5  # thrust bound sample spacing between nodes (s)
    lift: bool = True  # EE positions, forces and thrust at the knots as variables (splines.Spline.lift)
    swing_samples: int = 4  # clearance samples per swing polynomial


@dataclass(frozen=True)
class Gait:
    contacts: int = 4  # contact phases per arm, N_i
    polys_per_phase: int = 3  # cubic pieces per swing (EE motion) and per contact (EE force)
    order: tuple[str, ...] = ()  # swing order of the initial-guess crawl gait (default: LH LF RH RF)
    lead_in: float = 1.5  # s with all arms in contact before the first swing (docked start)
    lead_out: float = 1.5  # s with all arms in contact at the end
    approach: float = 6.0  # s of the first (approach) swing when arms start free
    window: float = 0.2  # s each gait switch time may move away from its initial guess
    min_phase: float = 0.3  # s, shortest phase


@dataclass(frozen=True)
class Thrusters:
    enabled: bool = True
    segments: int = 6  # N_b, each made of three cubic pieces
    window: float = 0.2  # s each segment switch time may move from its initial guess


@dataclass(frozen=True)
class SolverOptions:
    max_iter: int = 500
    # 1e-4: 27-37 % fewer IPOPT iterations than 1e-6 on the four cases, costs 0.13-0.21 % higher
    tol: float = 1e-4
    hessian: str = "exact"  # or "limited-memory"
    print_level: int = 5
    mumps_pivot_order: int = 5  # METIS: 2-8x faster than the default here (measured)
    # MUMPS row/column scaling off (IPOPT's default 77 = automatic). Measured (both stages, IPOPT
    # wall time, checker passing either way): case1-x 101 iterations / 13.6 s with 77 -> 55 / 4.3 s
    # with 0 (same cost 1.13031); case1-xy 62 / 13.0 s -> 47 / 4.3 s; case2-approach 132 / 23.2 s
    # -> 75 / 6.5 s. With 77, ~20 of case1-x's 59 stage-1 iterations took a large Hessian
    # regularization (lg(rg) ~ 3) and tiny steps; with 0 stage 1 takes 20 iterations, none.
    mumps_scaling: int = 0
    # IPOPT's linear solver. MUMPS ships with CasADi and is the default; the HSL solvers come from a
    # library the user supplies (hsllib; HSL licenses it, so no package here ships it). MUMPS's
    # factorizations are 77 % of a case1-x solve (docs/decisions.md, "IPOPT with MUMPS").
    linear_solver: str = "mumps"
    hsllib: str = ""  # path of the HSL library (libhsl.so / libcoinhsl.so); "" = $SPACECRAWL_HSLLIB or IPOPT's default
    ipopt: tuple[tuple[str, Any], ...] = ()  # further IPOPT options ([solver.ipopt]), applied after spacecrawl's own


@dataclass(frozen=True)
class Scenario:
    name: str
    source: str
    robot: str
    surface: Surface
    surface_table: dict
    duration: float
    start_pos: tuple[float, float, float]
    start_euler: tuple[float, float, float]
    docked: bool
    goal_pos: tuple[float, float, float]
    goal_euler: tuple[float, float, float]
    clearance: float
    gait: Gait = field(default_factory=Gait)
    thrusters: Thrusters = field(default_factory=Thrusters)
    costs: Costs = field(default_factory=Costs)
    disc: Discretization = field(default_factory=Discretization)
    solver: SolverOptions = field(default_factory=SolverOptions)
    start_vel: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m/s, body velocity at t = 0 (a replan's start)
    start_euler_rate: tuple[float, float, float] = (0.0, 0.0, 0.0)  # rad/s, Euler-angle rates at t = 0

    def with_changes(self, *, thrusters: bool | None = None, polys_per_phase: int | None = None,
                     contacts: int | None = None, duration: float | None = None,
                     print_level: int | None = None) -> "Scenario":
        """A modified copy (the CLI's variant flags and the studies)."""
        s = self
        if thrusters is not None:
            s = dataclasses.replace(s, thrusters=dataclasses.replace(s.thrusters, enabled=thrusters))
        if polys_per_phase is not None:
            if not 2 <= polys_per_phase <= 5:
                raise ConfigError(f"polys per phase must be 2..5 (got {polys_per_phase})")
            s = dataclasses.replace(s, gait=dataclasses.replace(s.gait, polys_per_phase=polys_per_phase))
        if contacts is not None:
            if contacts < (1 if not s.docked else 2):
                raise ConfigError(f"contacts must be >= {1 if not s.docked else 2} (got {contacts})")
            s = dataclasses.replace(s, gait=dataclasses.replace(s.gait, contacts=contacts))
        if duration is not None:
            if not np.isfinite(duration) or duration <= 0:
                raise ConfigError(f"duration must be > 0 (got {duration})")
            s = dataclasses.replace(s, duration=float(duration))
        if print_level is not None:
            s = dataclasses.replace(s, solver=dataclasses.replace(s.solver, print_level=print_level))
        return s


def load_scenario(name_or_path: str | Path) -> Scenario:
    path = resolve_config(name_or_path, "scenarios")
    return parse_scenario(load_toml(path, "scenarios"), source=str(path), base_dir=path.parent,
                          name=Path(path).stem)


def parse_scenario(data: dict, source: str = "<scenario>", base_dir: Path | None = None,
                   name: str = "scenario") -> Scenario:
    top = Section(data, "", source)
    robot = top.string("robot", "reference")
    duration = top.number("duration", positive=True)
    surf_sec = top.section("surface", {})
    surface = parse_surface(surf_sec, base_dir)
    start = top.section("start")
    start_pos = start.vector("base_pos", 3)
    start_euler = start.vector("base_euler", 3, (0.0, 0.0, 0.0))
    docked = start.boolean("docked", True)
    start_vel = start.vector("base_vel", 3, (0.0, 0.0, 0.0))
    start_rate = start.vector("euler_rate", 3, (0.0, 0.0, 0.0))
    start.done()
    goal = top.section("goal")
    goal_pos = goal.vector("base_pos", 3)
    goal_euler = goal.vector("base_euler", 3, (0.0, 0.0, 0.0))
    goal.done()
    con = top.section("constraints", {})
    clearance = con.number("clearance", 0.05, nonneg=True)
    con.done()

    g = top.section("gait", {})
    d = Gait()
    gait = Gait(contacts=g.integer("contacts", d.contacts, minimum=1),
                polys_per_phase=g.integer("polys_per_phase", d.polys_per_phase, minimum=1),
                order=tuple(_strings(g, "order")), lead_in=g.number("lead_in", d.lead_in, nonneg=True),
                lead_out=g.number("lead_out", d.lead_out, nonneg=True),
                approach=g.number("approach", d.approach, positive=True),
                window=g.number("window", d.window, nonneg=True),
                min_phase=g.number("min_phase", d.min_phase, positive=True))
    if not 2 <= gait.polys_per_phase <= 5:
        g.fail("gait.polys_per_phase", f"must be 2..5 (got {gait.polys_per_phase})")
    if docked and gait.contacts < 2:
        g.fail("gait.contacts", "must be >= 2 when the arms start docked (one step needs two contacts)")
    g.done()

    th = top.section("thrusters", {})
    dt = Thrusters()
    thrusters = Thrusters(enabled=th.boolean("enabled", dt.enabled),
                          segments=th.integer("segments", dt.segments, minimum=1),
                          window=th.number("window", dt.window, nonneg=True))
    th.done()

    c = top.section("cost", {})
    dc = Costs()
    costs = Costs(force=c.vector("force", 3, dc.force, nonneg=True),
                  base_vel=c.vector("base_vel", 3, dc.base_vel, nonneg=True),
                  thrust=c.number("thrust", dc.thrust, nonneg=True),
                  base_rate=c.number("base_rate", dc.base_rate, nonneg=True),
                  swing_vel=c.number("swing_vel", dc.swing_vel, nonneg=True),
                  force_rate=c.number("force_rate", dc.force_rate, nonneg=True))
    c.done()

    ds = top.section("discretization", {})
    dd = Discretization()
    disc = Discretization(dynamics_dt=ds.number("dynamics_dt", dd.dynamics_dt, positive=True),
                          box_dt=ds.number("box_dt", dd.box_dt, positive=True),
                          thrust_dt=ds.number("thrust_dt", dd.thrust_dt, positive=True),
                          swing_samples=ds.integer("swing_samples", dd.swing_samples, minimum=1),
                          lift=ds.boolean("lift", dd.lift))
    ds.done()

    so = top.section("solver", {})
    dso = SolverOptions()
    linear_solver = so.string("linear_solver", dso.linear_solver, choices=LINEAR_SOLVERS)
    solver = SolverOptions(max_iter=so.integer("max_iter", dso.max_iter, minimum=1),
                           tol=so.number("tol", dso.tol, positive=True),
                           hessian=so.string("hessian", dso.hessian, choices=("exact", "limited-memory")),
                           print_level=so.integer("print_level", dso.print_level, minimum=0),
                           mumps_pivot_order=so.integer("mumps_pivot_order", dso.mumps_pivot_order, minimum=0),
                           mumps_scaling=so.integer("mumps_scaling", dso.mumps_scaling, minimum=-2),
                           linear_solver=linear_solver, hsllib=_hsllib(so, base_dir, linear_solver.startswith("ma")),
                           ipopt=_ipopt_extras(so))
    so.done()
    top.done()
    return Scenario(name=name, source=source, robot=robot, surface=surface, surface_table=dict(data.get("surface", {})),
                    duration=duration, start_pos=start_pos, start_euler=start_euler, docked=docked,
                    goal_pos=goal_pos, goal_euler=goal_euler, clearance=clearance, gait=gait,
                    thrusters=thrusters, costs=costs, disc=disc, solver=solver, start_vel=start_vel,
                    start_euler_rate=start_rate)


LINEAR_SOLVERS = ("mumps", "ma27", "ma57", "ma77", "ma86", "ma97", "spral")
HSLLIB_ENV = "SPACECRAWL_HSLLIB"
# IPOPT options that have a [solver] key of their own: one place per setting
OWN_IPOPT_KEYS = {"tol": "tol", "max_iter": "max_iter", "print_level": "print_level",
                  "hessian_approximation": "hessian", "linear_solver": "linear_solver", "hsllib": "hsllib",
                  "mumps_pivot_order": "mumps_pivot_order", "mumps_scaling": "mumps_scaling"}


def _hsllib(so: Section, base_dir: Path | None, hsl_solver: bool) -> str:
    """solver.hsllib (relative to the scenario file), else $SPACECRAWL_HSLLIB when an HSL solver is
    chosen; a named file must exist."""
    v = so.string("hsllib", "")
    where = "solver.hsllib"
    if not v and hsl_solver:
        v, where = os.environ.get(HSLLIB_ENV, ""), HSLLIB_ENV
    if not v:
        return ""
    path = Path(v).expanduser()
    if not path.is_absolute() and base_dir is not None and where == "solver.hsllib":
        path = base_dir / path
    if not path.is_file():
        so.fail(where, f"names no file ({v!r}): it must be the path of an HSL library such as libcoinhsl.so")
    return str(path)


def _ipopt_extras(so: Section) -> tuple[tuple[str, Any], ...]:
    """[solver.ipopt]: IPOPT option name -> string, integer or number (true/false -> "yes"/"no")."""
    sec = so.section("ipopt", {})
    out = []
    for key in sorted(sec.data):
        if key in OWN_IPOPT_KEYS:
            sec.fail(f"solver.ipopt.{key}", f"has a key of its own: set solver.{OWN_IPOPT_KEYS[key]} instead")
        v = sec.raw(key)
        if isinstance(v, bool):
            v = "yes" if v else "no"
        if not isinstance(v, (str, int, float)) or (isinstance(v, float) and not np.isfinite(v)):
            sec.fail(f"solver.ipopt.{key}", f"must be a string or a finite number (got {v!r})")
        out.append((key, v))
    sec.done()
    return tuple(out)


def _strings(sec: Section, key: str) -> list[str]:
    v = sec.raw(key, [])
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        sec.fail(f"{sec.where}.{key}", f"must be a list of arm names (got {v!r})")
    return v
