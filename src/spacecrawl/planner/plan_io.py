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
`phase_contact/<arm>` says which phases are contacts).
DIR/plan.json holds the summary: scenario, status, solve_time_s, iterations, cost,
max_constraint_violation, thrusters, final_base_pos_error_m, peak_contact_force_N, rms_base_acc.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spacecrawl.errors import SpacecrawlError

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

    def copy(self) -> "Plan":
        kw = {k: np.array(getattr(self, k), copy=True) for k in ARRAYS}
        return Plan(**kw, arm_names=tuple(self.arm_names), robot=self.robot, surface=dict(self.surface),
                    splines={k: v.copy() for k, v in self.splines.items()},
                    switch={k: v.copy() for k, v in self.switch.items()},
                    phase_contact={k: v.copy() for k, v in self.phase_contact.items()},
                    summary=dict(self.summary))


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
    np.savez_compressed(d / "plan.npz", **arrays)
    summary = {k: plan.summary.get(k) for k in SUMMARY_KEYS}
    summary.update({k: v for k, v in plan.summary.items() if k not in summary})
    (d / "plan.json").write_text(json.dumps(summary, indent=2, default=_jsonable) + "\n")
    return d


def load_plan(plan_dir: str | Path) -> Plan:
    d = Path(plan_dir)
    f = d / "plan.npz" if d.is_dir() else d
    if not f.is_file():
        raise SpacecrawlError(f"no plan at {d} (expected {f})")
    try:
        z = np.load(f, allow_pickle=False)
        kw = {k: z[k] for k in ARRAYS}
        plan = Plan(**kw, arm_names=tuple(str(a) for a in z["arm_names"]), robot=str(z["robot"]),
                    surface=json.loads(str(z["surface"])),
                    splines={k[7:]: z[k] for k in z.files if k.startswith("spline/")},
                    switch={k[7:]: z[k] for k in z.files if k.startswith("switch/")},
                    phase_contact={k[14:]: z[k] for k in z.files if k.startswith("phase_contact/")})
    except (KeyError, ValueError, OSError) as e:
        raise SpacecrawlError(f"{f} is not a spacecrawl plan ({e})") from None
    js = f.parent / "plan.json"
    if js.is_file():
        plan.summary = json.loads(js.read_text())
    return plan


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(type(o))
