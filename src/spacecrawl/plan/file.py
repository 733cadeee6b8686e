"""The plan file: the contract between the planner, the controllers, RL and the evaluation.

DIR/plan.npz holds the 100 Hz samples
    t (K)  base_pos base_euler base_vel base_acc base_omega thrust_body (K,3)  thrusters (K,6)
    ee_pos ee_force (K,Z,3)  contact (K,Z) bool  arm_names (Z)
in the target frame O (z up, flat surface at z = 0), base_euler = (roll, pitch, yaw) with
R = Rz Ry Rx, base_omega in the target frame, thrust_body in the body frame acting at the body
origin, thrusters non-negative in the order +x,-x,+y,-y,+z,-z, ee_force the surface's force on
the robot. Plus `robot` (config name or path), `surface` (its config table as JSON), and the
spline parameters: `spline/<name>` (P,14) tables [start, dur, p0, v0, p1, v1] (see
splines.eval_packed) and `switch/<name>` switch times (phase j of an arm spans switch[j..j+1];
`phase_contact/<arm>` says which phases are contacts), and `solution/x`: the NLP's solution, from
which a replan starts (planner/replan.py; plans written before 2026-12-15 have none), with its
multipliers `solution/lam_x` and `solution/lam_g` (since 2026-12-25).
DIR/plan.json holds the summary: scenario, status, solve_time_s, iterations, cost,
max_constraint_violation, thrusters, final_base_pos_error_m, peak_contact_force_N, rms_base_acc.
"""

from __future__ import annotations

import json
import zipfile
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spacecrawl.errors import SpacecrawlError
from spacecrawl.paths import atomic_path, write_atomic

SAMPLE_HZ = 100.0
ARRAYS = ("t", "base_pos", "base_euler", "base_vel", "base_acc", "base_omega", "thrust_body", "thrusters",
          "ee_pos", "ee_force", "contact")
SUMMARY_KEYS = ("scenario", "status", "solve_time_s", "iterations", "cost", "max_constraint_violation",
                "thrusters", "final_base_pos_error_m", "peak_contact_force_N", "rms_base_acc")


@dataclass
class Plan:
    t: np.ndarray
    base_pos: np.ndarray
    base_euler: np.ndarray
    base_vel: np.ndarray
    base_acc: np.ndarray
    base_omega: np.ndarray
    thrust_body: np.ndarray
    thrusters: np.ndarray
    ee_pos: np.ndarray
    ee_force: np.ndarray
    contact: np.ndarray
    arm_names: tuple[str, ...]
    robot: str = "reference"
    surface: dict = field(default_factory=dict)
    splines: dict[str, np.ndarray] = field(default_factory=dict)
    switch: dict[str, np.ndarray] = field(default_factory=dict)
    phase_contact: dict[str, np.ndarray] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    solution: dict[str, np.ndarray] = field(default_factory=dict)  # the NLP's x (where a replan starts)

    def copy(self) -> Plan:
        kw = {k: np.array(getattr(self, k), copy=True) for k in ARRAYS}
        return Plan(**kw, arm_names=tuple(self.arm_names), robot=self.robot, surface=dict(self.surface),
                    splines={k: v.copy() for k, v in self.splines.items()},
                    switch={k: v.copy() for k, v in self.switch.items()},
                    phase_contact={k: v.copy() for k, v in self.phase_contact.items()},
                    summary=dict(self.summary), solution={k: v.copy() for k, v in self.solution.items()})


def save_plan(plan: Plan, out_dir: str | Path) -> Path:
    d = Path(out_dir)
    d.mkdir(parents=True, exist_ok=True)
    arrays: dict[str, Any] = {k: getattr(plan, k) for k in ARRAYS}
    arrays["arm_names"] = np.array(plan.arm_names)
    arrays["robot"] = np.array(plan.robot)
    arrays["surface"] = np.array(json.dumps(plan.surface))
    arrays.update({f"spline/{k}": v for k, v in plan.splines.items()})
    arrays.update({f"switch/{k}": v for k, v in plan.switch.items()})
    arrays.update({f"phase_contact/{k}": v for k, v in plan.phase_contact.items()})
    arrays.update({f"solution/{k}": v for k, v in plan.solution.items()})
    summary = {k: plan.summary.get(k) for k in SUMMARY_KEYS}
    summary.update({k: v for k, v in plan.summary.items() if k not in summary})
    write_atomic(d / "plan.json", json.dumps(summary, indent=2, default=_jsonable) + "\n")
    # plan.npz last and whole (written aside, then renamed): a plan library counts a plan as solved
    # when its plan.npz exists, so an interrupted save must not leave a truncated one
    with atomic_path(d / "plan.npz") as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
    return d


def check_arrays(name: str, arrays: dict[str, np.ndarray], n_arms: int) -> None:
    """Shapes, finiteness and uniform increasing time of a plan's sampled arrays: one-line errors
    (a truncated, edited or hand-made plan file must not reach the controllers or the checker)."""
    t = np.asarray(arrays["t"])
    if t.ndim != 1 or len(t) < 2:
        raise SpacecrawlError(f"plan '{name}' has {t.size if t.ndim else 0} time samples; need at least 2")
    K = len(t)
    if n_arms < 1:
        raise SpacecrawlError(f"plan '{name}' names no arms")
    shapes = {"base_pos": (K, 3), "base_euler": (K, 3), "base_vel": (K, 3), "base_acc": (K, 3), "base_omega": (K, 3),
              "thrust_body": (K, 3), "thrusters": (K, 6), "ee_pos": (K, n_arms, 3), "ee_force": (K, n_arms, 3),
              "contact": (K, n_arms)}
    for key, shape in shapes.items():
        if key not in arrays or arrays[key] is None:
            continue
        a = np.asarray(arrays[key])
        if a.shape != shape:
            raise SpacecrawlError(f"plan '{name}': {key} has shape {a.shape}, expected {shape} "
                                  f"({K} samples, {n_arms} arms)")
        if a.dtype != bool and not np.all(np.isfinite(a)):
            raise SpacecrawlError(f"plan '{name}': {key} contains NaN or infinity")
    if not np.all(np.isfinite(t)):
        raise SpacecrawlError(f"plan '{name}': t contains NaN or infinity")
    steps = np.diff(t)
    if np.any(steps <= 0) or np.ptp(steps) > 1e-6 * max(1.0, float(steps.mean())):
        raise SpacecrawlError(f"plan '{name}': time samples are not uniform and increasing")


def why_not_trackable(plan: Plan) -> str | None:
    """Why a plan should not be tracked, or None: the planner marked it failed, or its arrays stop
    before its duration (a plan cut short)."""
    status = plan.summary.get("status")
    if status is not None and status != "solved":
        return f"the planner marked it '{status}' (plan.json)"
    duration = plan.summary.get("duration_s")
    if duration is not None and float(plan.t[-1]) < float(duration) - 1.0 / SAMPLE_HZ:
        return f"its arrays end at {float(plan.t[-1]):.2f} s of its {float(duration):g} s duration"
    return None


def load_plan(plan_dir: str | Path) -> Plan:
    d = Path(plan_dir)
    f = d / "plan.npz" if d.is_dir() else d
    if not f.is_file():
        raise SpacecrawlError(f"no plan at {d} (expected {f})")
    try:
        with np.load(f, allow_pickle=False) as z:
            kw = {k: z[k] for k in ARRAYS}
            plan = Plan(**kw, arm_names=tuple(str(a) for a in np.atleast_1d(z["arm_names"])), robot=str(z["robot"]),
                        surface=json.loads(str(z["surface"])),
                        splines={k[7:]: z[k] for k in z.files if k.startswith("spline/")},
                        switch={k[7:]: z[k] for k in z.files if k.startswith("switch/")},
                        phase_contact={k[14:]: z[k] for k in z.files if k.startswith("phase_contact/")},
                        solution={k[9:]: z[k] for k in z.files if k.startswith("solution/")})
    except (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error) as e:
        why = f"missing array {e}" if isinstance(e, KeyError) else (str(e).strip().splitlines() or [type(e).__name__])[0]
        raise SpacecrawlError(f"{f} is not a readable spacecrawl plan ({why})") from None
    check_arrays(str(f), {k: getattr(plan, k) for k in ARRAYS}, len(plan.arm_names))
    js = f.parent / "plan.json"
    if js.is_file():
        try:
            plan.summary = json.loads(js.read_text())
        except (ValueError, OSError) as e:
            raise SpacecrawlError(f"{js} is not readable JSON ({e})") from None
        if not isinstance(plan.summary, dict):
            raise SpacecrawlError(f"{js} is not a plan summary (a JSON object)")
    return plan


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))
