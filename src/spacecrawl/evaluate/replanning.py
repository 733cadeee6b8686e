"""Receding-horizon replanning inside the tracking harness (`track --replan HZ`).

Every 1/HZ s (rounded up to the planner's body knots, where a replan can start) the harness
compares the state the controller observes with the plan in force. When the robot is off the plan
by more than the trigger's dead band, or an arm that should be docked is not, the planner
(planner/replan.py) re-solves from that state. The solve's wall time is simulated as latency: the
robot runs on the old plan for as many control steps as the solve took, then the controller
switches to the new plan (same clock, so no jump in time). A solve longer than the period delays
the next check. A failed replan leaves the last good plan in force, and the record says so.

Why a dead band: re-anchoring the plan at the measured state every period, whatever the
deviation, hands each small tracking error to the plan, and with the solve's latency the loop
drifted (measured on case1-x with impedance: body errors of 2-3 cm and 0.1 rad of yaw within 9 s,
and replans that no longer converged; docs/experiments.md, "Replanning"). Inside the dead band the
controller's own feedback corrects; the planner answers disturbances the controller alone cannot
plan around. `ReplanTrigger(always=True)` replans every period regardless.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from spacecrawl.control.interface import RobotState
from spacecrawl.control.track_plan import SERIES, TrackPlan
from spacecrawl.frames import euler_to_matrix, matrix_to_euler, quat_to_matrix
from spacecrawl.planner.replan import MeasuredState, Replanner, ReplanResult


@dataclass(frozen=True)
class ReplanTrigger:
    """When a scheduled check replans: any deviation from the plan in force beyond these."""
    position_m: float = 0.01  # the docking gate's reach; the impedance baseline's mean error is ~5 mm
    angle_rad: float = 0.03  # body orientation; nominal tracking stays within ~0.01 rad
    velocity_mps: float = 0.03  # body velocity (a 30 N s impulse on the ~60 kg robot is ~0.5 m/s)
    rate_radps: float = 0.05  # body angular velocity
    dock_grace_s: float = 0.3  # an arm counts as undocked this long after its planned touchdown (docking takes steps)
    always: bool = False  # replan at every check regardless (the ablation)

    def why(self, state: MeasuredState, plan: TrackPlan, k: int) -> str | None:
        """The reason to replan at sample k of `plan`, or None when the robot is on it."""
        if self.always:
            return "scheduled"
        settled = plan.contact[max(0, k - int(round(self.dock_grace_s / plan.dt))):k + 1].all(0)
        lost = settled & ~state.docked
        if lost.any():
            return "undocked " + ",".join(a for a, m in zip(plan.arm_names, lost) if m)
        dR = euler_to_matrix(plan.base_euler[k][None])[0].T @ euler_to_matrix(state.base_euler[None])[0]
        angle = float(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1.0, 1.0)))
        for what, dev, limit in (("position", np.linalg.norm(state.base_pos - plan.base_pos[k]), self.position_m),
                                 ("orientation", angle, self.angle_rad),
                                 ("velocity", np.linalg.norm(state.base_vel - plan.base_vel[k]), self.velocity_mps),
                                 ("angular rate", np.linalg.norm(state.base_omega - plan.base_omega[k]), self.rate_radps)):
            if dev > limit:
                return f"{what} off by {dev:.3g}"
        return None


@dataclass
class Pending:
    step: int  # control step at which the result takes effect
    result: ReplanResult
    record: dict


@dataclass
class ReplanLoop:
    """Schedules replans at `rate_hz` during one run and hands the harness each new plan."""
    replanner: Replanner
    rate_hz: float
    plan: TrackPlan  # the run's plan at the planner's sample rate (robot, surface and name for new plans)
    control_hz: float
    trigger: ReplanTrigger = field(default_factory=ReplanTrigger)
    records: list[dict] = field(default_factory=list)
    pending: Pending | None = None
    checks: int = 0

    def __post_init__(self) -> None:
        if not math.isfinite(self.rate_hz) or self.rate_hz <= 0:
            raise ValueError(f"replan rate must be > 0 Hz (got {self.rate_hz})")
        self.period = 1.0 / self.rate_hz
        self.knot_dt = float(self.replanner.sc.disc.dynamics_dt)
        self.end = float(self.replanner.knots[-1])
        self.next_t = self._on_knot(self.period)
        self.current = self.plan.subsampled(self.control_hz)  # the plan in force
        self.replanner.restart()

    def _on_knot(self, t: float) -> float:
        return math.ceil(t / self.knot_dt - 1e-6) * self.knot_dt

    def step(self, k: int, t: float, state: RobotState) -> TrackPlan | None:
        """At control step k (time t, before its command): the plan to switch to now, or None."""
        new = None
        if self.pending is not None and k >= self.pending.step:
            p, self.pending = self.pending, None
            if p.result.success:
                p.record["switched_at_s"] = t
                new = self.current = self._track_plan(p.result)
            else:
                p.record["kept_last_good_plan"] = True
        if self.pending is None and t >= self.next_t - 1e-9 and t < self.end - self.knot_dt / 2:
            self.checks += 1
            ms = measured(state, t)
            why = self.trigger.why(ms, self.current, k)
            self.next_t = self._on_knot(t + self.period)
            if why is not None:
                r = self.replanner.replan(ms)
                rec = {"t_s": r.t_knot, "why": why, "solve_time_s": r.solve_s, "status": r.status,
                       "iterations": r.iterations, "predicted_goal_error_m": r.predicted_goal_error_m,
                       "free_variables": r.free_variables, "switched_at_s": None}
                self.records.append(rec)
                delay = max(1, math.ceil(r.solve_s * self.control_hz - 1e-9))
                self.pending = Pending(k + delay, r, rec)
                self.next_t = self._on_knot(max(t + self.period, t + delay / self.control_hz))
        return new

    def _track_plan(self, r: ReplanResult) -> TrackPlan:
        arrays = {key: np.asarray(getattr(r.plan, key)) for key in SERIES}
        return replace(self.plan, **arrays, base_acc=np.asarray(r.plan.base_acc)).subsampled(self.control_hz)

    def summary(self) -> dict:
        """The tracking.json record: every replan, and their solve-time statistics."""
        times = np.array([r["solve_time_s"] for r in self.records])
        failed = [r for r in self.records if r["status"] != "solved"]
        return {"rate_hz": self.rate_hz, "trigger": asdict(self.trigger), "checks": self.checks,
                "count": len(self.records), "failures": len(failed),
                "solve_time_median_s": float(np.median(times)) if len(times) else None,
                "solve_time_max_s": float(times.max()) if len(times) else None,
                "late": int(np.sum(times > self.period)), "replans": self.records}


def measured(state: RobotState, t: float) -> MeasuredState:
    """The first environment of a RobotState as the planner's start state."""
    R = quat_to_matrix(np.asarray(state.base_quat)[:1])
    return MeasuredState(t=t, base_pos=np.asarray(state.base_pos[0], float),
                         base_euler=matrix_to_euler(R)[0], base_vel=np.asarray(state.base_lin_vel[0], float),
                         base_omega=np.asarray(state.base_ang_vel[0], float),
                         docked=np.asarray(state.docked[0], bool), ee_pos=np.asarray(state.ee_pos[0], float))
