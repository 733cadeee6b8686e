"""Receding-horizon replanning inside the tracking harness (`track --replan HZ`).

Every 1/HZ s (rounded up to the planner's body knots, where a replan can start) the harness
compares the robot with the plan in force: the deviation of the observed body state from the plan,
averaged over the last check period (a simple estimate: the observation noise of `noise-2x` is up
to 5 cm, five times the dead band). When that deviation is beyond the trigger's dead band, or an
arm that should be docked is not, the planner (planner/replan.py) re-solves from the plan's state
plus the averaged deviation (a replan for a lost dock or an event while the body is inside the
band starts from the plan's own state: its errors there are the controller's to correct). The solve's wall time (or `ReplanTrigger.latency_s`, for runs that must
not depend on the machine's load) is simulated as latency: the robot runs on the
old plan for as many control steps as the solve took, then the controller switches to the new plan
(same clock, so no jump in time). A solve longer than the period delays the next check. A failed
replan leaves the last good plan in force, and the record says so. A replan made for a deviation
or a lost dock is dropped at its switch when the robot is back inside the dead band by then (the
controller recovered while the planner solved), or has closed a fifth of the position deviation
the replan was anchored at (the controller is taking it back): switching would re-anchor the
targets at the deviation the check saw. A replan for an event (a new goal, a keep-out) re-plans to
the end and always switches; later replans rejoin the plan in force, which holds the event's answer. A
deviation or a lost dock must be seen at `persist_checks` consecutive checks before it replans
(the controller alone recovers from a short push), and the position band is above the body
errors the controller holds on its own. A position deviation the controller is closing fast enough
(back in the band within `recovering_s`) does not count, and nor does any deviation while no arm is
docked (free flight, `free_flight`: there a replan must run to the end and the controller holds the
approach alone), nor one before the robot has first docked every arm and `landing_s` after.

Why a dead band: re-anchoring the plan at the measured state every period, whatever the
deviation, hands each small tracking error to the plan, and with the solve's latency the loop
drifted (measured on case1-x with impedance: body errors of 2-3 cm and 0.1 rad of yaw within 9 s,
and replans that no longer converged; docs/decisions.md, "Replanning"). Inside the dead band the
controller's own feedback corrects; the planner answers disturbances the controller alone cannot
plan around. `ReplanTrigger(always=True)` replans every period regardless.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from spacecrawl.control.interface import RobotState
from spacecrawl.evaluate.events import EventLog
from spacecrawl.plan.track import SERIES, TrackPlan
from spacecrawl.geometry import euler_to_matrix, matrix_to_euler, quat_to_matrix
from spacecrawl.planner.replan import EVENT_MAX_ITER, MeasuredState, Replanner, ReplanResult


@dataclass(frozen=True)
class ReplanTrigger:
    """When a scheduled check replans: any averaged deviation from the plan in force beyond these."""
    # above the largest body error of a clean impedance run (9.9 mm on case1-x) and of one under 40 ms
    # of latency (1-1.7 cm), which the controller holds on its own
    position_m: float = 0.02
    angle_rad: float = 0.03  # body orientation; nominal tracking stays within ~0.01 rad
    velocity_mps: float = 0.03  # body velocity (a 30 N s impulse on the ~60 kg robot is ~0.5 m/s)
    rate_radps: float = 0.05  # body angular velocity
    dock_grace_s: float = 0.3  # an arm counts as undocked this long after its planned touchdown (docking takes steps)
    average_s: float = 0.2  # the deviation is averaged over this long before a check (observation noise)
    always: bool = False  # replan at every check regardless (the ablation)
    # consecutive checks that must find the same kind of reason (a deviation, or a lost dock) before
    # a replan: a disturbance the controller recovers from within one period is left to it
    persist_checks: int = 2
    # the latency a replan costs in the run: None, its solve's wall time (what the machine can do);
    # a number of seconds makes a run independent of the machine's load (the tests)
    latency_s: float | None = None
    # whether an arm that should be docked and is not is a reason to replan by itself; off, a lost
    # dock replans only once the body leaves the band (the replan then plans without that arm's force)
    lost_dock: bool = False
    # whether a deviation replans while no arm is docked (free flight): there a rejoin is infeasible
    # (planner/replan.py) and a replan to the end from case2-approach's push took 45 iterations (4 s,
    # two periods stale), while both controllers hold the approach alone (docs/faults.md); an event
    # replans in free flight all the same
    free_flight: bool = False
    # s: a position deviation that, carried on at the rate it is closing now, is back inside the band
    # within this long is the controller's recovery, not a reason to replan (case1-x's impulse: rl
    # closes 29 mm at 26 mm/s when it is checked; the replan it made, switched, raised its mean body
    # error 3.47 -> 4.13 mm); 0 turns it off
    recovering_s: float = 1.0
    # s: a deviation before the robot has first docked every arm, and this long after, is the
    # approach's and the landing's (docking impacts the planner does not model): the controller's to
    # hold. On case2-approach every replan made 0.3 s after the landing, with or without the push,
    # failed (40 iterations, 1.3 s) or was dropped at its switch (3 of 4)
    landing_s: float = 1.0

    def why(self, dev: "Deviation", err: "Deviation", lost: np.ndarray, arm_names: tuple[str, ...]) -> str | None:
        """The reason to replan, or None when the robot is on the plan. dev: the averaged deviation;
        err: its standard error, so that observation noise alone does not count as a deviation."""
        if self.always:
            return "scheduled"
        return self.undocked(lost, arm_names) or self.off(dev, err)

    def undocked(self, lost: np.ndarray, arm_names: tuple[str, ...]) -> str | None:
        """The arms that should be docked and are not, as a reason to replan (with `lost_dock`)."""
        if not self.lost_dock or not lost.any():
            return None
        return "undocked " + ",".join(a for a, m in zip(arm_names, lost) if m)

    def off(self, dev: "Deviation", err: "Deviation") -> str | None:
        """The first deviation beyond its band (plus the noise margin), as a reason to replan; none
        while the position deviation closes fast enough to be inside the band within recovering_s."""
        gap = float(np.linalg.norm(dev.pos))
        closing = float(np.dot(dev.pos, dev.vel)) / gap if gap > 0 else 0.0  # m/s along the deviation
        if self.recovering_s > 0 and closing < 0 and gap + closing * self.recovering_s < self.position_m:
            return None
        for what, f, limit in (("position", "pos", self.position_m), ("orientation", "rot", self.angle_rad),
                               ("velocity", "vel", self.velocity_mps), ("angular rate", "omega", self.rate_radps)):
            value, noise = np.linalg.norm(getattr(dev, f)), SIGNIFICANCE * np.linalg.norm(getattr(err, f))
            if value > limit + noise:
                return f"{what} off by {value:.3g}" + (f" (noise {noise:.2g})" if noise > 0.1 * limit else "")
        return None


SIGNIFICANCE = 2.0  # standard errors of the averaged deviation added to the dead band
BLEND_S = 0.5  # s over which the targets pass from the old plan to the new one after a switch
RECOVERED_SHARE = 0.8  # a replan for a deviation is dropped at its switch once the deviation is below this share of its anchor's: the controller is recovering


@dataclass(frozen=True)
class Deviation:
    """Observed body state minus the plan's, in the plan frame (rot: a small rotation vector)."""
    pos: np.ndarray
    rot: np.ndarray
    vel: np.ndarray
    omega: np.ndarray


ZERO = Deviation(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3))


@dataclass
class Pending:
    step: int  # control step at which the result takes effect
    result: ReplanResult
    record: dict
    droppable: bool = False  # replanned for a deviation or a lost dock, not for an event
    offset_m: float = 0.0  # the averaged position deviation the replan was anchored at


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
    seen_off: int = 0  # consecutive checks so far that found the robot off the plan
    seen_undocked: int = 0  # ... that found an arm undocked that should be docked
    events: EventLog | None = None  # goal changes and keep-outs (evaluate/events.py): each forces a replan
    landed_at: float | None = None  # when the robot first had every arm docked (-inf: it started so)

    def __post_init__(self) -> None:
        if not math.isfinite(self.rate_hz) or self.rate_hz <= 0:
            raise ValueError(f"replan rate must be > 0 Hz (got {self.rate_hz})")
        self.period = 1.0 / self.rate_hz
        self.knot_dt = float(self.replanner.sc.disc.dynamics_dt)
        self.end = float(self.replanner.knots[-1])
        self.next_t = self._on_knot(self.period)
        self.current = self.plan.subsampled(self.control_hz)  # the plan in force
        self.recent: deque[Deviation] = deque(maxlen=max(1, int(round(self.trigger.average_s * self.control_hz))))
        self.replanner.restart()

    def _on_knot(self, t: float) -> float:
        return math.ceil(t / self.knot_dt - 1e-6) * self.knot_dt

    def step(self, k: int, t: float, state: RobotState) -> TrackPlan | None:
        """At control step k (time t, before its command): the plan to switch to now, or None."""
        new = None
        self.recent.append(deviation(state, self.current, k))
        docked = np.asarray(state.docked[0], bool)
        if self.landed_at is None and docked.all():
            self.landed_at = t if k > 0 else -math.inf
        if self.pending is not None and k >= self.pending.step:
            p, self.pending = self.pending, None
            if not p.result.success:
                p.record["kept_last_good_plan"] = True
            elif p.droppable and self._recovered(k, state, p.offset_m):
                # the controller took the robot back (or docked the arm) while the planner solved: the
                # new plan, anchored at the state of the check, would hand that deviation back to the targets
                p.record["dropped_at_s"] = t
            else:
                p.record["switched_at_s"] = t
                new = self.current = blended(self.current, self._track_plan(p.result), k,
                                             int(round(BLEND_S * self.control_hz)))
                self.recent.clear()  # deviations from the old plan
                self.recent.append(deviation(state, self.current, k))
        if self.pending is None and t >= self.next_t - 1e-9 and t < self.end - self.knot_dt / 2:
            self.checks += 1
            dev, err = mean_deviation(self.recent)
            event = self._events_changed(t)
            off = self.trigger.off(dev, err)
            flying = not docked.any()
            landing = (docked.any() and self.landed_at is None) or (
                self.landed_at is not None and t < self.landed_at + self.trigger.landing_s)
            if not self.trigger.always and ((flying and not self.trigger.free_flight) or landing):
                off = None  # free flight or the landing: the controller's to hold
            undocked = self.trigger.undocked(self._lost(k, state), self.current.arm_names)
            self.next_t = self._on_knot(t + self.period)
            # each kind of reason counts its own consecutive checks: a push followed by a late dock is
            # two short troubles, not one that lasts
            self.seen_off = self.seen_off + 1 if off is not None else 0
            self.seen_undocked = self.seen_undocked + 1 if undocked is not None else 0
            need = 1 if self.trigger.always else self.trigger.persist_checks
            why = event or (undocked if self.seen_undocked >= need else None) or (off if self.seen_off >= need else None)
            if why is not None:
                self.seen_off = self.seen_undocked = 0
                if off is None:  # a lost dock or an event with the body inside the band: re-plan the
                    dev = ZERO  # forces and footholds from the plan's own state, not from its small errors
                r = self.replanner.replan(anchored(self.current, k, t, dev, state),
                                          to_end=event is not None,
                                          **({"max_iter": EVENT_MAX_ITER} if event else {}))
                rec = {"t_s": r.t_knot, "why": why, "solve_time_s": r.solve_s, "status": r.status,
                       "iterations": r.iterations, "predicted_goal_error_m": r.predicted_goal_error_m,
                       "free_variables": r.free_variables, "switched_at_s": None}
                self.records.append(rec)
                latency = r.solve_s if self.trigger.latency_s is None else self.trigger.latency_s
                delay = max(1, math.ceil(latency * self.control_hz - 1e-9))
                self.pending = Pending(k + delay, r, rec, droppable=event is None,
                                       offset_m=float(np.linalg.norm(dev.pos)) if why == off else 0.0)
                self.next_t = self._on_knot(max(t + self.period, t + delay / self.control_hz))
        return new

    def _events_changed(self, t: float) -> str | None:
        """Hand the replanner the goal and the keep-outs in force at t; the reason to replan when
        they changed since the last check."""
        if self.events is None:
            return None
        rp, why = self.replanner, []
        planned = rp.planned_sc
        goal, yaw = self.events.events.goal_in_force(t, np.array(planned.goal_pos), planned.goal_euler[2])
        if not np.allclose(goal, rp.sc.goal_pos) or not np.isclose(yaw, rp.sc.goal_euler[2]):
            rp.set_goal(goal, (planned.goal_euler[0], planned.goal_euler[1], yaw), since=t)
            why.append("goal changed")
        active = self.events.starts <= t
        discs = np.column_stack([self.events.centres[active], self.events.radii[active]])
        if discs.shape != rp.keepouts.shape or not np.allclose(discs, rp.keepouts):
            rp.set_keepouts(discs)
            why.append("keep-out")
        return " and ".join(why) or None

    def _recovered(self, k: int, state: RobotState, offset_m: float) -> bool:
        """At a replan's switch: the deviation from the plan in force, averaged as at a check, is
        inside the trigger's dead band again with no docked arm lost, or at most RECOVERED_SHARE of
        the position deviation the replan was anchored at (offset_m; the controller is taking it
        back, and the new plan would undo that)."""
        if self.trigger.always:
            return False
        dev, err = mean_deviation(self.recent)
        if self.trigger.why(dev, err, self._lost(k, state), self.current.arm_names) is None:
            return True
        return offset_m > 0 and float(np.linalg.norm(dev.pos)) < RECOVERED_SHARE * offset_m

    def _lost(self, k: int, state: RobotState) -> np.ndarray:
        """Arms the plan has had docked for dock_grace_s that are not docked."""
        c = self.current.contact
        settled = c[max(0, k - int(round(self.trigger.dock_grace_s * self.control_hz))):k + 1].all(0)
        return settled & ~np.asarray(state.docked[0], bool)

    def _track_plan(self, r: ReplanResult) -> TrackPlan:
        arrays = {key: np.asarray(getattr(r.plan, key)) for key in SERIES}
        return replace(self.plan, **arrays, base_acc=np.asarray(r.plan.base_acc)).subsampled(self.control_hz)

    def summary(self) -> dict:
        """The tracking.json record: every replan, and their solve-time statistics."""
        times = np.array([r["solve_time_s"] for r in self.records])
        failed = [r for r in self.records if r["status"] != "solved"]
        return {"rate_hz": self.rate_hz, "trigger": asdict(self.trigger), "checks": self.checks,
                "count": len(self.records), "failures": len(failed),
                "dropped": sum("dropped_at_s" in r for r in self.records),
                "solve_time_median_s": float(np.median(times)) if len(times) else None,
                "solve_time_max_s": float(times.max()) if len(times) else None,
                "late": int(np.sum(times > self.period)), "replans": self.records}


def deviation(state: RobotState, plan: TrackPlan, k: int) -> Deviation:
    """The first environment's observed body state minus plan sample k."""
    R_plan = euler_to_matrix(plan.base_euler[k][None])[0]
    dR = R_plan.T @ quat_to_matrix(np.asarray(state.base_quat)[:1])[0]
    rot = R_plan @ (0.5 * np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]]))
    return Deviation(np.asarray(state.base_pos[0]) - plan.base_pos[k], rot,
                     np.asarray(state.base_lin_vel[0]) - plan.base_vel[k],
                     np.asarray(state.base_ang_vel[0]) - plan.base_omega[k])


def mean_deviation(devs) -> tuple[Deviation, Deviation]:
    """The mean of deviations and its standard error (zero from fewer than two samples)."""
    stack = {f: np.array([getattr(d, f) for d in devs]) for f in ("pos", "rot", "vel", "omega")}
    n = len(devs)
    mean = Deviation(*(a.mean(0) for a in stack.values()))
    err = Deviation(*((a.std(0, ddof=1) / np.sqrt(n)) if n > 1 else np.zeros(3) for a in stack.values()))
    return mean, err


def anchored(plan: TrackPlan, k: int, t: float, dev: Deviation, state: RobotState) -> MeasuredState:
    """The state a replan starts from: plan sample k plus the averaged deviation; docks as observed."""
    angle = float(np.linalg.norm(dev.rot))
    axis = dev.rot / angle if angle > 0 else np.zeros(3)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    dR = np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K  # Rodrigues, world-frame rotation
    R = dR @ euler_to_matrix(plan.base_euler[k][None])[0]
    return MeasuredState(t=t, base_pos=plan.base_pos[k] + dev.pos, base_euler=matrix_to_euler(R[None])[0],
                         base_vel=plan.base_vel[k] + dev.vel, base_omega=plan.base_omega[k] + dev.omega,
                         docked=np.asarray(state.docked[0], bool), ee_pos=np.asarray(state.ee_pos[0], float))


def blended(old: TrackPlan, new: TrackPlan, k: int, steps: int) -> TrackPlan:
    """`new` from sample k on, shifted at k onto `old` (no jump in any target) and fading to `new`
    over `steps` samples (a quintic smoothstep); before k, `old`. The contact flags are new's."""
    s = np.clip((np.arange(new.n_samples) - k) / max(steps, 1), 0.0, 1.0)
    fade = 1.0 - s ** 3 * (10 - 15 * s + 6 * s * s)
    out = {}
    for key in SERIES[1:]:
        a_old, a_new = np.asarray(getattr(old, key)), np.asarray(getattr(new, key))
        if a_new.dtype == bool:
            out[key] = np.concatenate([a_old[:k], a_new[k:]])
            continue
        w = fade.reshape((-1,) + (1,) * (a_new.ndim - 1))
        mixed = a_new + (a_old[k] - a_new[k]) * w
        out[key] = np.concatenate([a_old[:k], mixed[k:]])
    acc_old, acc_new = old.body_acc, new.body_acc
    out["base_acc"] = np.concatenate([acc_old[:k], acc_new[k:] + (acc_old[k] - acc_new[k]) * fade[k:, None]])
    return replace(new, **out)
