"""The one formulation: assembles the NLP of paper §3 from named variable, constraint and cost
families. Adding a constraint is one file in constraints/ and one entry in CONSTRAINTS.

Where each constraint is sampled (the one place that says it):
  dynamics        at every body-spline knot (every disc.dynamics_dt, default 0.1 s), once
  body continuity at every interior knot: equal second derivatives from both sides (C2 body
                  splines), so m a matches the (smooth) forces between the samples too
  kinematic box   every disc.box_dt s (default 0.1 s), shrunk by kinematic_box.MARGIN
  least reach     at the box's times, for arms whose mount sets min_reach (grown by the same margin)
  thruster bounds at the nodes (bounds) and every disc.thrust_dt s (default 0.5 s)
  swing clearance disc.swing_samples per swing piece, in phase-local time
  on surface      once per contact phase (the EE is constant there)
  surface extent  once per contact phase: the foothold over the surface patch, inside its edges
  gait order      once per pair of consecutive swings (linear in the switch times)
  start / goal    pose and rest at both ends: bounds on the body spline's first and last nodes
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from spacecrawl.errors import ConfigError
from spacecrawl.planner import constraints as _c  # noqa: F401
from spacecrawl.planner.constraints import (arm_reach, body_continuity, contact_surface, dynamics, gait_order,
                                             kinematic_box, surface_extent, swing_clearance, thrusters)
from spacecrawl.planner.costs import (base_rate, base_velocity, body_reference, contact_force, force_rate,
                                      swing_velocity, thrust)
from spacecrawl.geometry import euler_to_matrix as rotation_np
from spacecrawl.planner.nlp import Problem
from spacecrawl.planner.scenario import Costs, Discretization, Scenario
from spacecrawl.planner.splines import Spline
from spacecrawl.planner.timing import Timeline, gait_timelines, thrust_timeline
from spacecrawl.planner.variables.base import body_spline, knots, smoothstep
from spacecrawl.planner.variables.durations import switch_times
from spacecrawl.planner.variables.ee import ArmSplines, arm_splines
from spacecrawl.planner.variables.reference import Reference, body_reference as reference_variables
from spacecrawl.planner.variables.thrust import thrust_spline
from spacecrawl.robot import load_robot
from spacecrawl.robot.centroidal import CentroidalModel, centroidal_model
from spacecrawl.surface import Surface

CONSTRAINTS = (dynamics, body_continuity, kinematic_box, contact_surface, surface_extent, swing_clearance, thrusters,
               gait_order, arm_reach)
# (term, Costs field holding its weight); None: the weight is a variable of its own (body_reference)
COSTS = ((contact_force, "force"), (base_velocity, "base_vel"), (thrust, "thrust"), (base_rate, "base_rate"),
         (swing_velocity, "swing_vel"), (force_rate, "force_rate"), (body_reference, None))


@lru_cache(maxsize=8)
def robot_model(robot: str) -> CentroidalModel:
    """Centroidal model per robot config (building it compiles a MuJoCo model, so cache it)."""
    return centroidal_model(load_robot(robot))


@dataclass
class Parts:
    """Everything the constraint and cost families read."""
    model: CentroidalModel
    surface: Surface
    costs: Costs
    disc: Discretization
    clearance: float
    thrusters_on: bool
    base_pos: Spline
    base_euler: Spline
    thrust: Spline
    arms: list[ArmSplines]
    thrust_switch: list[Any]
    knots: np.ndarray  # body spline knots = dynamics sample times
    box_times: np.ndarray
    thrust_times: np.ndarray
    timelines: dict[str, Timeline] = field(default_factory=dict)
    thrust_timeline: Timeline | None = None
    reference: Reference | None = None


@dataclass
class Formulation:
    scenario: Scenario
    prob: Problem
    parts: Parts
    build_s: float


def build(sc: Scenario, families: tuple | None = None, layout_only: bool = False) -> Formulation:
    """Assemble the NLP for scenario `sc` (all constraint families unless `families` is given).

    layout_only: only the variables, their bounds and initial guess (no lifted samples, no
    constraints or costs): the numbers a new start or goal changes, in milliseconds."""
    t0 = time.perf_counter()
    model = robot_model(sc.robot)
    validate(sc, model)
    prob = Problem()
    T = sc.duration
    g = sc.gait
    tls = gait_timelines(model.arm_names, T, g.contacts, sc.docked, g.order, g.lead_in, g.lead_out,
                         g.approach, g.window, g.min_phase)
    ttl = thrust_timeline(T, sc.thrusters.segments, sc.thrusters.window, g.min_phase)

    # body splines with a smooth initial guess (descent first when starting free)
    tk = knots(T, sc.disc.dynamics_dt)
    p_guess, v_guess, e_guess, ed_guess = body_guess(sc, tk)
    base_pos = body_spline(prob, "base_pos", tk, p_guess, v_guess, np.array(sc.start_pos), np.array(sc.goal_pos),
                           np.array(sc.start_vel))
    base_eul = body_spline(prob, "base_euler", tk, e_guess, ed_guess, np.array(sc.start_euler),
                           np.array(sc.goal_euler), np.array(sc.start_euler_rate))
    ref = reference_variables(prob, p_guess, e_guess)

    lo, hi = thrusters.axis_bounds(model.thrust_max)
    th_switch = switch_times(prob, "thrust.switch", ttl, fixed=not sc.thrusters.enabled)
    th = thrust_spline(prob, ttl, th_switch, sc.thrusters.enabled, lo, hi)

    arms = []
    R0 = rotation_np(np.array([sc.start_euler]))[0]
    for i, a in enumerate(model.arm_names):
        tl = tls[a]
        sw = switch_times(prob, f"ee.{a}.switch", tl)
        start_ee = np.array(sc.start_pos) + R0 @ model.nominal_ee[i]
        guesses = []
        for j, c in enumerate(tl.contact):
            if c:
                tm = 0.5 * (tl.guess[j] + tl.guess[j + 1])
                guesses.append(_stance_point(sc, model, tk, p_guess, e_guess, i, tm))
        first_fixed = None
        if sc.docked:
            first_fixed = start_ee.copy()
            first_fixed[2] = float(sc.surface.height(start_ee[0], start_ee[1]))
        arms.append(arm_splines(prob, a, tl, sw, g.polys_per_phase, guesses, first_fixed,
                                None if sc.docked else start_ee, lift=1.5 * sc.clearance + 0.02))

    box_t = np.linspace(0.0, T, max(1, int(np.ceil(T / sc.disc.box_dt - 1e-9))) + 1)
    n_th = max(1, int(np.ceil(T / sc.disc.thrust_dt - 1e-9)))
    parts = Parts(model, sc.surface, sc.costs, sc.disc, sc.clearance, sc.thrusters.enabled, base_pos, base_eul,
                  th, arms, th_switch, tk, box_t, np.linspace(0.0, T, n_th + 1), tls, ttl, ref)
    if layout_only:
        return Formulation(sc, prob, parts, time.perf_counter() - t0)
    if sc.disc.lift:
        for sp in [th] + [s for arm in arms for s in (arm.force, arm.motion)]:
            sp.lift(prob, tk)
    for fam in (families if families is not None else CONSTRAINTS):
        fam.add(prob, parts)
    for mod, key in COSTS:
        w = getattr(sc.costs, key) if key is not None else 1.0
        w = 1.0 if isinstance(w, tuple) and any(w) else w  # per-axis weights live inside the term
        if key == "thrust" and not sc.thrusters.enabled:
            continue
        prob.cost(mod.NAME, w, mod.term(parts))
    return Formulation(sc, prob, parts, time.perf_counter() - t0)


def pack_outputs(form: Formulation) -> tuple[list[str], list[Any]]:
    """The plan's spline coefficients and switch times, named, as expressions of x (the `pack` function)."""
    p = form.parts
    names, outs = [], []
    for sp in (p.base_pos, p.base_euler, p.thrust):
        names.append(f"spline/{sp.name}")
        outs.append(sp.packed())
    for arm in p.arms:
        for sp in (arm.motion, arm.force):
            names.append(f"spline/{sp.name}")
            outs.append(sp.packed())
        names.append(f"switch/{arm.arm}")
        outs.append(ca.vertcat(*[ca.SX(s) for s in arm.switch]))
    names.append("switch/thrust")
    outs.append(ca.vertcat(*[ca.SX(s) for s in p.thrust_switch]))
    return names, outs


def body_guess(sc: Scenario, tk: np.ndarray):
    """Initial guess: quintic blend start -> goal; a free start first descends over the approach swing."""
    T = sc.duration
    p0, p1 = np.array(sc.start_pos), np.array(sc.goal_pos)
    e0, e1 = np.array(sc.start_euler), np.array(sc.goal_euler)
    if sc.docked:
        s, sd = smoothstep(tk / T)
        P = p0 + np.outer(s, p1 - p0)
        V = np.outer(sd / T, p1 - p0)
    else:
        ta = sc.gait.approach
        z_target = float(sc.surface.height(p0[0], p0[1])) + robot_model(sc.robot).initial_height
        sz, szd = smoothstep(tk / ta)
        sx, sxd = smoothstep((tk - ta) / (T - ta))
        P = np.empty((len(tk), 3))
        V = np.empty((len(tk), 3))
        P[:, :2] = p0[:2] + np.outer(sx, p1[:2] - p0[:2])
        V[:, :2] = np.outer(sxd / (T - ta), p1[:2] - p0[:2])
        P[:, 2] = p0[2] + sz * (z_target - p0[2]) + sx * (p1[2] - z_target)
        V[:, 2] = szd / ta * (z_target - p0[2]) + sxd / (T - ta) * (p1[2] - z_target)
    s, sd = smoothstep(tk / T)
    return P, V, e0 + np.outer(s, e1 - e0), np.outer(sd / T, e1 - e0)


def _stance_point(sc, model, tk, P, E, i, t):
    d = np.array([np.interp(t, tk, P[:, k]) for k in range(3)])
    e = np.array([np.interp(t, tk, E[:, k]) for k in range(3)])
    p = d + rotation_np(e[None])[0] @ model.nominal_ee[i]
    p[2] = float(sc.surface.height(p[0], p[1]))
    return p


def validate(sc: Scenario, model: CentroidalModel) -> None:
    """Physical consistency of start and goal with the robot and surface (one-line errors)."""
    src = sc.source
    for what, pos in (("start", sc.start_pos), ("goal", sc.goal_pos)):
        h = float(sc.surface.height(pos[0], pos[1]))
        if pos[2] <= h:
            raise ConfigError(f"{src}: {what}.base_pos is below the surface (z = {pos[2]:g} m, "
                              f"surface at {h:.3f} m)")
    for what, pos, eul, must_reach in (("start", sc.start_pos, sc.start_euler, sc.docked),
                                       ("goal", sc.goal_pos, sc.goal_euler, True)):
        R = rotation_np(np.array([eul]))[0]
        for i, a in enumerate(model.arm_names):
            ee = np.array(pos) + R @ model.nominal_ee[i]
            h = float(sc.surface.height(ee[0], ee[1]))
            # the EE may sit up to xi_z below its nominal point (minus a margin for the box's x/y)
            if must_reach and not (ee[2] - model.box_half_size[i][2] * 0.9 <= h <= ee[2] + model.box_half_size[i][2] * 0.9):
                raise ConfigError(f"{src}: at the {what} pose arm {a} cannot reach the surface "
                                  f"(nominal EE at z = {ee[2]:.3f} m, surface at {h:.3f} m, box +-{model.box_half_size[i][2]:g} m)")
            if not must_reach and ee[2] < h:
                raise ConfigError(f"{src}: at the free start arm {a}'s EE is below the surface")
            if must_reach and not sc.surface.contains(ee[0], ee[1], surface_extent.MARGIN):
                (rx, ry), (cx, cy) = sc.surface.extent, sc.surface.center
                raise ConfigError(f"{src}: at the {what} pose arm {a}'s foothold ({ee[0]:.2f}, {ee[1]:.2f}) m is off "
                                  f"the surface (x in {cx - rx:g}..{cx + rx:g} m, y in {cy - ry:g}..{cy + ry:g} m)")
    if not sc.docked and not sc.thrusters.enabled:
        raise ConfigError(f"{src}: a free-floating start needs thrusters (thrusters.enabled = false)")
    if np.linalg.norm(np.array(sc.goal_pos[:2]) - np.array(sc.start_pos[:2])) / sc.duration > 0.5:
        raise ConfigError(f"{src}: duration T = {sc.duration:g} s is too short for the distance "
                          f"(average body speed above 0.5 m/s)")
