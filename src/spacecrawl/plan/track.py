"""The trackable plan: the part of a plan file the controllers, training and evaluation read, and
the one adapter from the plan file (plan/file.py).

`TrackPlan` holds the sampled arrays of the plan contract (docs/plan_file.md: `t`, `base_pos`, `base_euler`,
`base_vel`, `base_omega`, `thrust_body`, `ee_pos`, `ee_force`, `contact`, `arm_names`) plus the
robot and surface objects they refer to. Tests build one directly; `load_track_plan` reads a plan
directory through plan/file.py and converts it here, in one place.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from spacecrawl.errors import SpacecrawlError
from spacecrawl.robot.description import RobotDescription
from spacecrawl.surface import FlatSurface, Surface

if TYPE_CHECKING:
    from spacecrawl.plan.targets import Targets


# the sampled arrays of a plan, all indexed by sample along their first axis
SERIES = ("t", "base_pos", "base_euler", "base_vel", "base_omega", "thrust_body", "ee_pos", "ee_force", "contact")


@dataclass(frozen=True)
class TrackPlan:
    t: np.ndarray  # (K,) s, uniform
    base_pos: np.ndarray  # (K, 3) body origin, target frame
    base_euler: np.ndarray  # (K, 3) roll, pitch, yaw; R = Rz Ry Rx
    base_vel: np.ndarray  # (K, 3)
    base_omega: np.ndarray  # (K, 3) target frame
    thrust_body: np.ndarray  # (K, 3) N, body frame
    ee_pos: np.ndarray  # (K, zeta, 3)
    ee_force: np.ndarray  # (K, zeta, 3) N, force of the surface on the robot
    contact: np.ndarray  # (K, zeta) bool
    arm_names: tuple[str, ...]
    robot: RobotDescription
    surface: Surface
    name: str = "plan"
    base_acc: np.ndarray | None = None  # (K, 3)
    not_trackable: str | None = None  # why the plan file says it should not be tracked (plan_io.why_not_trackable)

    @property
    def n_samples(self) -> int:
        return len(self.t)

    @property
    def dt(self) -> float:
        return float(self.t[1] - self.t[0])

    def validate(self) -> None:
        """Shapes, finiteness, uniform time and arms that match the robot: one-line errors."""
        from spacecrawl.plan.file import check_arrays

        check_arrays(self.name, {k: getattr(self, k) for k in SERIES + ("base_acc",)}, len(self.arm_names))
        if tuple(self.arm_names) != tuple(self.robot.arm_names):
            raise SpacecrawlError(f"plan '{self.name}' has arms {list(self.arm_names)} but its robot "
                                  f"'{self.robot.name}' has {list(self.robot.arm_names)}")

    def subsampled(self, hz: float) -> "TrackPlan":
        """Every k-th sample so that samples are 1/hz apart (the paper plays 100 Hz plans at 50 Hz)."""
        stride = (1.0 / hz) / self.dt
        if abs(stride - round(stride)) > 1e-6 or round(stride) < 1:
            raise SpacecrawlError(f"plan '{self.name}' is sampled every {self.dt:g} s, which does not divide "
                                  f"the control period 1/{hz:g} s")
        s = int(round(stride))
        if s == 1:
            return self
        return self._sliced(slice(None, None, s))

    def window(self, k0: int) -> "TrackPlan":
        """The plan from sample k0 on, its clock restarted at 0 (controllers index plans by time)."""
        w = self._sliced(slice(k0, None))
        return replace(w, t=w.t - w.t[0])

    def _sliced(self, sl: slice) -> "TrackPlan":
        cut = {k: getattr(self, k)[sl] for k in SERIES}
        if self.base_acc is not None:
            cut["base_acc"] = self.base_acc[sl]
        return replace(self, **cut)

    @cached_property
    def ee_vel(self) -> np.ndarray:
        """(K, zeta, 3) EE velocity, differentiated from the samples (the plan file has none)."""
        return np.gradient(np.asarray(self.ee_pos, float), self.t, axis=0)

    @cached_property
    def ee_acc(self) -> np.ndarray:
        return np.gradient(self.ee_vel, self.t, axis=0)

    @cached_property
    def body_acc(self) -> np.ndarray:
        """(K, 3) the plan's body acceleration, or its velocity differentiated when it has none."""
        if self.base_acc is not None:
            return np.asarray(self.base_acc, float)
        return np.gradient(np.asarray(self.base_vel, float), self.t, axis=0)

    def targets(self, k: int, n_envs: int = 1) -> "Targets":
        """The plan at sample k as controller targets, repeated over n_envs environments."""
        from spacecrawl.plan.bank import PlanBank

        return PlanBank([self]).targets(np.zeros(n_envs, int), np.full(n_envs, k))


def load_track_plan(path: str | Path) -> TrackPlan:
    """Read a plan directory written by `spacecrawl plan` (plan/file.py)."""
    from spacecrawl.plan import file as plan_io

    p = Path(path)
    if not p.exists():
        raise SpacecrawlError(f"plan directory not found: {p}")
    plan = plan_io.load_plan(p)
    d = p if p.is_dir() else p.parent
    tp = from_planner_plan(plan, name=d.name, base_dir=d)
    return replace(tp, not_trackable=plan_io.why_not_trackable(plan))


def from_planner_plan(plan, name: str = "plan", base_dir: Path | None = None) -> TrackPlan:
    """Convert a `plan.file.Plan` to a TrackPlan: resolve its robot (config name or path)
    and surface (config table) to objects, and check the arrays."""
    from spacecrawl.config import Section
    from spacecrawl.robot import load_robot
    from spacecrawl.surface import parse_surface

    robot = plan.robot if isinstance(plan.robot, RobotDescription) else load_robot(plan.robot or "reference")
    if isinstance(plan.surface, Surface):
        surface = plan.surface
    elif plan.surface:
        surface = parse_surface(Section(dict(plan.surface), "surface", f"plan '{name}'"), base_dir)
    else:
        surface = FlatSurface()
    tp = TrackPlan(
        t=np.asarray(plan.t, float), base_pos=np.asarray(plan.base_pos, float),
        base_euler=np.asarray(plan.base_euler, float), base_vel=np.asarray(plan.base_vel, float),
        base_omega=np.asarray(plan.base_omega, float), thrust_body=np.asarray(plan.thrust_body, float),
        ee_pos=np.asarray(plan.ee_pos, float), ee_force=np.asarray(plan.ee_force, float),
        contact=np.asarray(plan.contact, bool), arm_names=tuple(str(a) for a in plan.arm_names),
        robot=robot, surface=surface, name=name,
        base_acc=None if getattr(plan, "base_acc", None) is None else np.asarray(plan.base_acc, float))
    tp.validate()
    return tp
