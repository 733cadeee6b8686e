"""Plan checker, independent of the solver: re-derives every physical requirement from the
sampled 100 Hz arrays of a plan file (plus the robot model and the surface it names).

Checks and limits (docs/plan_file.md):
  dynamics_linear    max |m a - sum f - R u|  <= 2 % of max m|a|
  dynamics_angular   max |I w' + w x I w - torques| (w' by finite differences) <= 2 % of the peak torque
  contact_fixed      EE displacement within each contact phase <= 1 mm
  contact_on_surface |p_z - m(p_x, p_y)| in contact <= 1 mm
  swing_force_zero   |f| in swing <= 1e-6 N
  swing_above_surface  EE height above the surface >= -1 mm throughout each swing
  swing_mid_clearance  height - delta >= -2 mm in mid-swing (the middle half of each swing)
  kinematic_box      |R^T (p - d) - p_n| <= xi + 1 mm
  arm_reach          |(R^T (p - d) - m)_xy| >= min_reach - 1 mm (arms whose mount sets one)
  thrusters          every thruster in [0, max] (1 % slack), thrust_body = pairs' differences
  final_pose         |d_b(T) - goal| <= 1 cm (when the plan records its goal)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spacecrawl.config import Section
from spacecrawl.planner.constraints.swing_clearance import CLEAR_FROM
from spacecrawl.geometry import euler_to_matrix as rotation_np
from spacecrawl.plan.file import Plan
from spacecrawl.robot.centroidal import CentroidalModel
from spacecrawl.surface import Surface, parse_surface


@dataclass
class Check:
    name: str
    value: float
    limit: float
    unit: str
    passed: bool

    def line(self) -> str:
        mark = "ok  " if self.passed else "FAIL"
        return f"  {mark} {self.name:<20} {self.value:11.4g} {self.unit:<5} (limit {self.limit:.4g})"


@dataclass
class Report:
    checks: list[Check]

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def get(self, name: str) -> Check:
        return next(c for c in self.checks if c.name == name)

    def text(self) -> str:
        head = "plan check: " + ("PASSED" if self.passed else "FAILED")
        return "\n".join([head] + [c.line() for c in self.checks])


def plan_surface(plan: Plan) -> Surface:
    return parse_surface(Section(dict(plan.surface), "surface", "plan.npz"))


def _runs(flags: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) index ranges where flags is True."""
    f = np.concatenate([[False], flags.astype(bool), [False]])
    d = np.diff(f.astype(int))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def check_plan(plan: Plan, model: CentroidalModel, surface: Surface | None = None,
               clearance: float | None = None, goal: np.ndarray | None = None) -> Report:
    surface = surface or plan_surface(plan)
    if clearance is None:
        clearance = float(plan.summary.get("clearance_m", 0.0))
    if goal is None and plan.summary.get("goal_base_pos") is not None:
        goal = np.asarray(plan.summary["goal_base_pos"], float)
    t, m = plan.t, model.mass
    R = rotation_np(plan.base_euler)
    fu = np.einsum("kij,kj->ki", R, plan.thrust_body)
    F = plan.ee_force.sum(1)
    out: list[Check] = []

    # linear dynamics
    ma = m * plan.base_acc
    r_lin = np.linalg.norm(ma - F - fu, axis=1)
    scale = max(np.linalg.norm(ma, axis=1).max(), 1e-3)
    out.append(Check("dynamics_linear", 100 * r_lin.max() / scale, 2.0, "%", r_lin.max() <= 0.02 * scale))

    # angular dynamics, with w' from finite differences of the sampled w (independent of the spline)
    c = plan.base_pos + np.einsum("kij,j->ki", R, model.com_offset)
    Iw = np.einsum("kij,jl,kml->kim", R, model.inertia, R)
    w = plan.base_omega
    wd = np.gradient(w, t, axis=0)
    lhs = np.einsum("kij,kj->ki", Iw, wd) + np.cross(w, np.einsum("kij,kj->ki", Iw, w))
    tau = np.cross(plan.base_pos - c, fu) + np.cross(plan.ee_pos - c[:, None], plan.ee_force).sum(1)
    r_ang = np.linalg.norm(lhs - tau, axis=1)[1:-1]
    scale_a = max(np.linalg.norm(tau, axis=1).max(), np.linalg.norm(lhs, axis=1).max(), 1e-2)
    out.append(Check("dynamics_angular", 100 * r_ang.max() / scale_a, 2.0, "%", r_ang.max() <= 0.02 * scale_a))

    move, off, swing_low, mid_low, swing_f = 0.0, 0.0, np.inf, np.inf, 0.0
    for i in range(len(plan.arm_names)):
        p, f, con = plan.ee_pos[:, i], plan.ee_force[:, i], plan.contact[:, i].astype(bool)
        for a, b in _runs(con):
            move = max(move, np.linalg.norm(p[a:b] - p[a], axis=1).max())
            off = max(off, np.abs(p[a:b, 2] - surface.height(p[a:b, 0], p[a:b, 1])).max())
        for a, b in _runs(~con):
            h = p[a:b, 2] - surface.height(p[a:b, 0], p[a:b, 1])
            swing_low = min(swing_low, h.min())
            t0 = t[a - 1] if a > 0 else t[0]
            t1 = t[b] if b < len(t) else t[-1]
            sig = (t[a:b] - t0) / max(t1 - t0, 1e-9)
            mid = (sig >= CLEAR_FROM) & (sig <= 1 - CLEAR_FROM)
            if mid.any():
                mid_low = min(mid_low, (h[mid] - clearance).min())
            swing_f = max(swing_f, np.abs(f[a:b]).max())
    out.append(Check("contact_fixed", 1e3 * move, 1.0, "mm", move <= 1e-3))
    out.append(Check("contact_on_surface", 1e3 * off, 1.0, "mm", off <= 1e-3))
    out.append(Check("swing_force_zero", swing_f, 1e-6, "N", swing_f <= 1e-6))
    swing_low = 0.0 if swing_low == np.inf else swing_low
    mid_low = 0.0 if mid_low == np.inf else mid_low
    out.append(Check("swing_above_surface", 1e3 * swing_low, -1.0, "mm", swing_low >= -1e-3))
    out.append(Check("swing_mid_clearance", 1e3 * mid_low, -2.0, "mm", mid_low >= -2e-3))

    rel = np.einsum("kji,kaj->kai", R, plan.ee_pos - plan.base_pos[:, None]) - model.nominal_ee[None]
    excess = (np.abs(rel) - model.box_half_size[None]).max()
    out.append(Check("kinematic_box", 1e3 * excess, 1.0, "mm", excess <= 1e-3))
    limited = model.min_reach > 0
    if limited.any():  # the shortfall below each arm's least reach, the worst over time
        reach = np.linalg.norm((rel + model.nominal_ee[None] - model.mount_pos[None])[..., :2], axis=-1)
        short = (model.min_reach[None, limited] - reach[:, limited]).max()
        out.append(Check("arm_reach", 1e3 * short, 1.0, "mm", short <= 1e-3))

    th, tm = plan.thrusters, np.asarray(model.thrust_max)
    diff = np.stack([th[:, 0] - th[:, 1], th[:, 2] - th[:, 3], th[:, 4] - th[:, 5]], -1)
    worst_th = max(float(-th.min()), float((th - 1.01 * tm).max()), float(np.abs(diff - plan.thrust_body).max()))
    out.append(Check("thrusters", worst_th, 0.0, "N", worst_th <= 1e-6))
    if goal is not None:
        e = float(np.linalg.norm(plan.base_pos[-1] - goal))
        out.append(Check("final_pose", 1e3 * e, 10.0, "mm", e <= 1e-2))
    return Report(out)
