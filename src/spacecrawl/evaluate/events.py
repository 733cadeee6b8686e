"""Events in the environment during a run, given by the user in a small TOML file (`spacecrawl
track --events FILE`): the goal moves (an operator retargets the robot), or a disc of the surface
becomes forbidden for docking (a keep-out zone: an antenna deploys, a panel heats).

    # the goal's body pose moves 0.3 m across track at 8 s
    [[goal_change]]
    t = 8.0                 # s into the run
    move = [0.0, 0.3, 0.0]  # m, added to the goal's body position
    yaw = 0.0               # rad, added to the goal's yaw (default 0)

    # from 4 s no arm may dock within 0.12 m of LF's next planned foothold
    [[keepout]]
    t = 4.0
    arm = "LF"              # centred on this arm's first planned touchdown after t ...
    radius = 0.12           # m
    # center = [0.9, 0.4]   # ... or on this point of the surface (x, y), m

A dock that engages inside an active keep-out disc is recorded as an event and fails the run;
so does a final body position further than LOST_GOAL_M from the goal in force (the plan's last
pose plus every goal change so far). tracking.json's "events" holds both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spacecrawl.config import load_toml
from spacecrawl.errors import ConfigError

LOST_GOAL_M = 0.05  # m: a run that ends further from the goal in force has not reached it


@dataclass(frozen=True)
class GoalChange:
    t: float
    move: tuple[float, float, float]
    yaw: float = 0.0


@dataclass(frozen=True)
class Keepout:
    t: float
    radius: float
    center: tuple[float, float] | None = None  # a point of the surface, or
    arm: str | None = None  # the arm whose next planned touchdown after t is the centre


@dataclass(frozen=True)
class Events:
    goal_changes: tuple[GoalChange, ...] = ()
    keepouts: tuple[Keepout, ...] = ()

    def __bool__(self) -> bool:
        return bool(self.goal_changes or self.keepouts)

    def goal_in_force(self, t: float, goal_pos: np.ndarray, goal_yaw: float) -> tuple[np.ndarray, float]:
        """The goal's body position and yaw at time t: the plan's, moved by every change so far."""
        pos, yaw = np.array(goal_pos, float), float(goal_yaw)
        for g in self.goal_changes:
            if g.t <= t:
                pos, yaw = pos + np.asarray(g.move, float), yaw + g.yaw
        return pos, yaw

    def keepout_discs(self, plan: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(K,) start times, (K, 2) centres and (K,) radii of the keep-outs on `plan` (a TrackPlan):
        an arm's keep-out is centred on its first planned touchdown after its time."""
        t0, centres, radii = [], [], []
        for k in self.keepouts:
            if k.center is not None:
                c = np.asarray(k.center, float)
            else:
                c = next_touchdown(plan, k.arm, k.t)
            t0.append(k.t)
            centres.append(c)
            radii.append(k.radius)
        return np.array(t0, float), np.array(centres, float).reshape(-1, 2), np.array(radii, float)


def touchdowns(plan: Any, i: int) -> np.ndarray:
    """The samples at which arm i's planned swings end (swing -> contact)."""
    c = np.asarray(plan.contact[:, i], bool)
    return np.flatnonzero(~c[:-1] & c[1:]) + 1


def next_touchdown(plan: Any, arm: str, t: float) -> np.ndarray:
    """(x, y) of `arm`'s first planned touchdown (swing -> contact) after time t."""
    if arm not in plan.arm_names:
        raise ConfigError(f"keep-out arm {arm!r} is not one of the plan's arms ({', '.join(plan.arm_names)})")
    i = plan.arm_names.index(arm)
    down = touchdowns(plan, i)
    down = down[plan.t[down] > t]
    if not len(down):
        raise ConfigError(f"keep-out on arm {arm}: the plan has no touchdown of {arm} after t = {t:g} s")
    return np.asarray(plan.ee_pos[down[0], i, :2], float)


def load_events(path: str | Path) -> Events:
    """The events of a TOML file; a missing or malformed file is one ConfigError line."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"--events {path}: no such file")
    data = load_toml(path)
    unknown = set(data) - {"goal_change", "keepout"}
    if unknown:
        raise ConfigError(f"{path}: unknown table(s) {', '.join(sorted(unknown))} (expected [[goal_change]], [[keepout]])")
    goals = tuple(_goal(path, i, e) for i, e in enumerate(_list(path, data, "goal_change")))
    keeps = tuple(_keepout(path, i, e) for i, e in enumerate(_list(path, data, "keepout")))
    if not goals and not keeps:
        raise ConfigError(f"{path}: no events ([[goal_change]] or [[keepout]] tables)")
    return Events(goals, keeps)


def _list(path: Path, data: dict, key: str) -> list[dict]:
    v = data.get(key, [])
    if not isinstance(v, list) or not all(isinstance(e, dict) for e in v):
        raise ConfigError(f"{path}: {key} must be an array of tables ([[{key}]])")
    return v


def _keys(path: Path, what: str, e: dict, allowed: set[str]) -> None:
    bad = set(e) - allowed
    if bad:
        raise ConfigError(f"{path}: {what}: unknown key(s) {', '.join(sorted(bad))} (allowed: {', '.join(sorted(allowed))})")


def _number(path: Path, what: str, e: dict, key: str, default: float | None = None, positive: bool = False) -> float:
    if key not in e:
        if default is None:
            raise ConfigError(f"{path}: {what}: {key} is missing")
        return default
    v = e[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ConfigError(f"{path}: {what}: {key} must be a finite number (got {v!r})")
    if positive and v <= 0:
        raise ConfigError(f"{path}: {what}: {key} must be positive (got {v:g})")
    return float(v)


def _vector(path: Path, what: str, e: dict, key: str, n: int) -> tuple[float, ...]:
    v = e.get(key)
    if not isinstance(v, list) or len(v) != n or not all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in v):
        raise ConfigError(f"{path}: {what}: {key} must be {n} finite numbers (got {v!r})")
    return tuple(float(x) for x in v)


def _time(path: Path, what: str, e: dict) -> float:
    t = _number(path, what, e, "t")
    if t < 0:
        raise ConfigError(f"{path}: {what}: t must be >= 0 s (got {t:g})")
    return t


def _goal(path: Path, i: int, e: dict) -> GoalChange:
    what = f"goal_change {i + 1}"
    _keys(path, what, e, {"t", "move", "yaw"})
    return GoalChange(_time(path, what, e), _vector(path, what, e, "move", 3), _number(path, what, e, "yaw", 0.0))


def _keepout(path: Path, i: int, e: dict) -> Keepout:
    what = f"keepout {i + 1}"
    _keys(path, what, e, {"t", "radius", "center", "arm"})
    if ("center" in e) == ("arm" in e):
        raise ConfigError(f"{path}: {what}: give either center = [x, y] or arm = \"NAME\"")
    arm = e.get("arm")
    if arm is not None and not isinstance(arm, str):
        raise ConfigError(f"{path}: {what}: arm must be an arm's name (got {arm!r})")
    center = _vector(path, what, e, "center", 2) if "center" in e else None
    return Keepout(_time(path, what, e), _number(path, what, e, "radius", positive=True), center, arm)


@dataclass
class EventLog:
    """What the events did in one run (evaluate/runner.py): the keep-outs resolved on the plan and
    every dock that engaged inside an active one."""
    events: Events
    starts: np.ndarray
    centres: np.ndarray
    radii: np.ndarray
    arm_names: tuple[str, ...]
    keepout_docks: list[dict] = field(default_factory=list)

    @classmethod
    def on(cls, events: Events, plan: Any) -> "EventLog":
        return cls(events, *events.keepout_discs(plan), tuple(plan.arm_names))

    def after_step(self, t: float, engaged: np.ndarray, ee_pos: np.ndarray) -> None:
        """Record the docks engaged in the step ending at t ((zeta,) flags, (zeta, 3) EE positions)
        that lie inside an active keep-out disc."""
        if not len(self.radii) or not engaged.any():
            return
        active = self.starts <= t
        inside = np.linalg.norm(ee_pos[:, None, :2] - self.centres[None], axis=-1) < self.radii[None]  # (zeta, K)
        hit = engaged[:, None] & inside & active[None]
        for arm, k in zip(*np.nonzero(hit)):
            self.keepout_docks.append({"t": round(float(t), 4), "arm": self.arm_names[arm], "keepout": int(k) + 1,
                                       "distance_m": float(np.linalg.norm(ee_pos[arm, :2] - self.centres[k]))})

    def summary(self, t_end: float, final_pos: np.ndarray, goal_pos: np.ndarray, goal_yaw: float) -> dict:
        """tracking.json's "events": the goal in force at the end and how far the body ended from
        it, the keep-outs, the docks inside them, and whether the run is lost."""
        goal, yaw = self.events.goal_in_force(t_end, goal_pos, goal_yaw)
        err = float(np.linalg.norm(np.asarray(final_pos, float) - goal))
        return {"goal_changes": [{"t": g.t, "move": list(g.move), "yaw": g.yaw} for g in self.events.goal_changes],
                "goal_in_force": goal.tolist(), "goal_yaw_in_force": yaw, "final_goal_error_m": err,
                "keepouts": [{"t": float(s), "center": c.tolist(), "radius": float(r)}
                             for s, c, r in zip(self.starts, self.centres, self.radii)],
                "keepout_docks": self.keepout_docks,
                "lost": bool(err > LOST_GOAL_M or self.keepout_docks)}
