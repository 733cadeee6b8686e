"""Receding-horizon replanning: re-solve a maneuver from a measured state, on the running plan's
own compiled problem.

A replan at body knot t_k keeps the problem structure of the plan it replans, so it needs no
symbolic build and no new solver (a set-up costs seconds; a replan must take well under its
period). Only bounds change:
  - the gait timing is held: every switch time stays at the running plan's value, so the replan
    starts in the gait phase the robot is in (a replan to the end, below, may free the switch
    times from SWITCH_LEAD_S on, within their gait windows: `free_timing`);
  - the body's node at t_k is pinned to the measured pose and velocity, and its node at the rejoin
    knot t_k + horizon to the running plan's: the replan re-plans [t_k, t_k + horizon] and rejoins
    the running plan there (at the end of the maneuver, the goal); in free flight (no arm docked)
    it re-plans to the end, since thrust alone cannot rejoin;
  - an arm docked more than FOOTHOLD_TOL_M from its planned foothold has the foothold moved to where
    its dock holds; an arm that should be docked but is not pulls no force at its next force nodes;
  - a body reference (variables/reference.py) pulls the replan back to the first plan with weight
    reference_weight, as a tracking controller would: without it the replans carried each
    disturbance on as a slow excursion that the controller could not follow (docs/decisions.md,
    "Replanning");
  - every constraint row that samples a time before t_k or after the rejoin is dropped
    (lbg = -inf, ubg = inf), and so is the C2 body join at t_k; every variable that no remaining
    row reads, or that a row at or after the rejoin reads (but the C2 join there), is pinned at the
    running plan's value, so that IPOPT removes it (fixed_variable_treatment make_parameter) and the
    plan from the rejoin on stays the running plan, consistent; rows left with no free variable are
    dropped too;
  - an inequality the measured state violates within RELAX_S of t_k is widened by that violation,
    fading out: the robot is where it is, and the planner's limits are conservative.
After an event (evaluate/events.py) the replans run to the end instead of rejoining: set_goal moves
the final node's bounds, the running plan and the reference to a new goal (planner/retarget.py);
set_keepouts moves every upcoming foothold inside a keep-out disc out of it and pins it there.
The initial point is the running plan with the measured deviation faded out over the horizon. The
new plan keeps the original clock (t = 0 at the maneuver's start), so a controller switches to it
by index.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from spacecrawl.errors import SpacecrawlError
from spacecrawl.planner import heap, solve as _solve
from spacecrawl.planner.constraints import body_continuity
from spacecrawl.plan.file import Plan
from spacecrawl.planner.scenario import Scenario

# A dock holds within a few mm of its planned foothold (the gate's tolerance); such a foothold stays
# where the plan has it, since pinning it to the measured point can leave the kinematic box at the
# goal infeasible by those mm (measured on case1-x: the replan at 19.1 s). Beyond this it is moved.
FOOTHOLD_TOL_M = 0.01
# An arm that should be docked but is not pulls no force at its contact phase's force nodes in the
# next UNDOCKED_HOLD_S (the force spline ramps there from its value now; zeroing every sample
# instead over-determines the cubic pieces: infeasible, measured): long enough to carry the robot
# to the next replan, short enough that a dock that engages late is used again.
UNDOCKED_HOLD_S = 1.0
# s: a switch time this close to the replan's start (or before it) is held in a free-timing replan,
# so that the phase the robot is in does not end before the new plan takes effect
SWITCH_LEAD_S = 0.5
# s: a replan's inequality rows this close to t_k are widened by what the measured state violates
# (Replanner._relaxed), fading to their own bounds here
RELAX_S = 1.0
HORIZON_S = 3.0  # re-planned span before the rejoin (measured on case1-x: 2 s was no faster, 5 s slower)
KEEPOUT_MARGIN_M = 0.02  # a foothold moved out of a keep-out disc lands this far outside its edge
# s after an arm steps off a foothold moved out of a keep-out onto its next one, a keep-out's replan
# rejoins the running plan (case1-x, LF's first touchdown 3.5 s ahead: 3,210 free variables against
# 6,024 to the end, 2 iterations against 3; 0.5 s: the same iterations; 2 s: 3,537 variables)
KEEPOUT_REJOIN_S = 1.0
# weight of the pull back to the first plan (1/m^2 s, 1/rad^2 s): with 1e3 a replan after the 30 N s
# impulse gave 6.3 mm mean body error on case1-x (no replanning: 6.2 mm; weight 0: 9.2 mm)
REFERENCE_WEIGHT = 1e3
# IPOPT for a replan: a small barrier parameter, the same optimality tolerance as a plan's (1e-4),
# and a primal-only warm start (IPOPT's own least-squares multipliers): the running plan's
# multipliers belong to rows a replan drops, and starting from them took 17-60 iterations where
# the primal-only start took 11-31 (the replans of one impulse run on case1-x).
# In 21 recorded replans (impulse, noise-2x and latency runs on case1-x) every one that converged took
# at most 30 iterations, and the 4 that did not used all of 60 (0.9-1.2 s): beyond 40 a replan is
# two periods late and stale, and the last good plan stays in force.
REPLAN_MAX_ITER = 40
# a replan that answers an event (a new goal, a keep-out: evaluate/events.py) re-plans to the end
# once, not every period: case1-x's goal moved 0.3 m at 8 s took 24 iterations from the plan's own
# state, 40 were not enough from a tracked one
EVENT_MAX_ITER = 100
# MUMPS orders a replan's KKT system by AMD (0), not the plan's METIS (5): its analysis, once per
# replan, is cheaper, and on case1-x the event replans took 15-20 % less (medians of 5: a keep-out
# 0.28-0.31 s against 0.35-0.37 s, a goal change 0.27-0.28 s against 0.31-0.34 s; rejoins equal).
# IPOPT's watchdog tries the full step after 2 shortened ones (its default: 10): a goal replan of a
# freshly solved case1-x backtracked 7-14 times a step for 5 iterations before its watchdog took the
# full step; with 2, 8 -> 5 iterations (medians of 3 in one process: 0.60-0.73 -> 0.46 s), the
# other replans unchanged.
REPLAN_IPOPT = {"ipopt.mu_init": 1e-5, "ipopt.tol": 1e-4, "ipopt.warm_start_init_point": "no",
                "ipopt.bound_push": 1e-6, "ipopt.bound_frac": 1e-6, "ipopt.print_level": 0,
                "ipopt.mumps_pivot_order": 0, "ipopt.watchdog_shortened_iter_trigger": 2}
# a replan to the end (an event's, or one in free flight) starts from the running plan's multipliers
# where they are known (a plan solved here, or a plan file that stores them): its rows are the
# plan's from t_k on. On
# case1-x's goal moved 0.3 / 0.1 m at 8 s: 8 / 6 -> 8 / 4 iterations, a keep-out 17 -> 14. A
# rejoining replan does not: from a displaced state the small test crawl's then found a cheaper
# optimum whose thrust overshoots its bound by 5 N between the constraint samples (plan check failed)
WARM_IPOPT = {"ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-6,
              "ipopt.warm_start_mult_bound_push": 1e-6}


@dataclass(frozen=True)
class MeasuredState:
    """What a replan starts from, in the plan's frame and on its clock."""
    t: float  # s; replans run at body-spline knots (scenario.disc.dynamics_dt), t is snapped to the nearest
    base_pos: np.ndarray  # (3,)
    base_euler: np.ndarray  # (3,) roll, pitch, yaw
    base_vel: np.ndarray  # (3,)
    base_omega: np.ndarray  # (3,) angular velocity in the plan frame
    docked: np.ndarray  # (Z,) bool
    ee_pos: np.ndarray  # (Z, 3) EE positions (a docked EE's is its foothold)


@dataclass
class ReplanResult:
    plan: Plan
    success: bool
    status: str
    solve_s: float  # wall time of the replan, bounds included (what the harness counts as latency)
    iterations: int
    t_knot: float  # the knot the replan starts at
    predicted_goal_error_m: float  # |planned final body position - goal|
    free_variables: int


def euler_rates(euler: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Euler-angle rates whose angular velocity (planner.kinematics.omega_np) is omega."""
    from spacecrawl.planner.kinematics import omega_np

    E = np.stack([omega_np(np.asarray(euler, float), np.eye(3)[j])[0] for j in range(3)], -1)
    return np.linalg.solve(E, np.asarray(omega, float))


class Replanner:
    """Replans scenario `sc` from measured states, starting from the solution x of the NLP that
    planned it (Result.x, or a plan file's `solution/x`) and, where given, its multipliers lam_x
    and lam_g (a warm start; without them IPOPT computes its own)."""

    def __init__(self, sc: Scenario, x: np.ndarray, lam_x: np.ndarray | None = None,
                 lam_g: np.ndarray | None = None, horizon: float = HORIZON_S,
                 reference_weight: float = REFERENCE_WEIGHT):
        self.sc = sc
        # built symbolically whatever the compiled cache holds (planner/compiled.py): CasADi's
        # virtual machine evaluates this problem's functions faster than the -O0 library (case1-x,
        # 24 replans: median 0.13 s against 0.21 s, the same iterations), and a replanner is made
        # once per run, so its set-up is paid once
        self.comp, _ = _solve.compile_problem(sc, symbolic=True)
        prob = self.comp.form.prob
        if not self.comp.derivatives:
            raise SpacecrawlError(f"replanning needs the exact Hessian ({sc.source}: solver.hessian = "
                                  f"'{sc.solver.hessian}')")
        if len(x) != prob.n_x:
            raise SpacecrawlError(f"the plan's solver state does not match scenario {sc.name} ({len(x)} variables; "
                                  f"the scenario builds {prob.n_x})")
        self.planned_sc = sc  # the scenario as planned (restart() returns to it)
        self.first = np.array(x, float).copy()  # its solution
        self.first_lam = None  # and its multipliers (x's bounds, the rows), when known
        if lam_x is not None and lam_g is not None:
            if len(lam_x) != prob.n_x or len(lam_g) != prob.n_g:
                raise SpacecrawlError(f"the plan's multipliers do not match scenario {sc.name} ({len(lam_x)}, "
                                      f"{len(lam_g)}; the scenario builds {prob.n_x}, {prob.n_g})")
            self.first_lam = (np.array(lam_x, float), np.array(lam_g, float))
        self.restart()
        self.base = _solve.arrays_for(self.comp, sc)
        rows, cols = self.comp.derivatives["jac_g"].sparsity_out("jac_g_x").get_triplet()  # which row reads which variable
        self.jac_rows, self.jac_cols = np.asarray(rows, int), np.asarray(cols, int)
        self.row_times = self.comp.row_time_function()
        family = np.empty(prob.n_g, object)
        for fam, first, n in prob.g_names:
            family[first:first + n] = fam
        self.join_rows = family == body_continuity.NAME
        self.knots = self.comp.form.parts.knots
        self.knot_dt = float(self.knots[1] - self.knots[0])
        self.horizon = horizon
        self.reference_weight = reference_weight

    def restart(self) -> None:
        """Replan from the plan this replanner was made for again (a new run of the same plan)."""
        if self.sc is not self.planned_sc:  # a goal change of the last run
            self.sc = self.planned_sc
            self.base = _solve.arrays_for(self.comp, self.sc)
        self.initial = self.first.copy()  # the reference the replans are pulled to
        self.keepouts = np.zeros((0, 3))  # (n, 3): centre x, y and radius of the keep-outs in force
        self.x = self.initial.copy()
        self.lam = None if self.first_lam is None else tuple(a.copy() for a in self.first_lam)

    @property
    def to_end(self) -> bool:
        """Whether a replan runs to the goal instead of rejoining: after a goal change or a keep-out."""
        return self.sc is not self.planned_sc or len(self.keepouts) > 0

    def set_goal(self, goal_pos: np.ndarray, goal_euler: np.ndarray, since: float = 0.0) -> None:
        """A new goal for the replans from now on: the final node's bounds move there, the running
        plan and the first plan (the reference the replans are pulled to) are moved to it
        (planner/retarget.py), from time `since` on (the goal's change, when it is made), and
        every replan re-plans to the end instead of rejoining."""
        from spacecrawl.planner import memory
        from spacecrawl.planner.retarget import retarget

        new = dataclasses.replace(self.sc, goal_pos=tuple(float(v) for v in goal_pos),
                                  goal_euler=tuple(float(v) for v in goal_euler))
        old = memory.poses_of(self.sc)
        self.x = retarget(self.x, old, self.comp, new, since)
        self.initial = retarget(self.initial, old, self.comp, new, since)
        self.sc, self.base = new, _solve.arrays_for(self.comp, new)

    def set_keepouts(self, discs: np.ndarray) -> None:
        """Keep-out discs (n, 3: centre x, y, radius) in force from now on: a replan moves every
        upcoming foothold inside one out of it (radially, KEEPOUT_MARGIN_M beyond its edge; a
        foothold at the centre moves back towards the arm's previous one) and pins it there (a
        disc is not convex: a free foothold could not be kept out of it by bounds), and re-plans
        to the end."""
        self.keepouts = np.asarray(discs, float).reshape(-1, 3)

    @classmethod
    def from_result(cls, sc: Scenario, r: _solve.Result) -> "Replanner":
        return cls(sc, r.x, r.lam_x, r.lam_g)

    # ---------------------------------------------------------------------------------------
    def replan(self, state: MeasuredState, max_iter: int = REPLAN_MAX_ITER,
               free_timing: bool = False, to_end: bool | None = None) -> ReplanResult:
        """Re-solve the next `horizon` s from `state` and rejoin the running plan there (after a
        goal change or a keep-out: to the end); on success the result becomes the running plan of
        the next replan. free_timing: the switch times later than SWITCH_LEAD_S from now move
        within their gait windows (only in a replan to the end: after a rejoin the running plan is
        timed by them); held by default. to_end: re-plan to the goal instead of rejoining (default:
        whether a goal change or a keep-out is in force)."""
        t0 = time.perf_counter()
        to_end = self.to_end if to_end is None else to_end
        form, prob, parts = self.comp.form, self.comp.form.prob, self.comp.form.parts
        k = int(np.argmin(np.abs(self.knots - state.t)))
        if k >= len(self.knots) - 1:
            raise SpacecrawlError(f"nothing left to replan at t = {state.t:.2f} s (the maneuver ends at "
                                  f"{self.knots[-1]:.2f} s)")
        tk = float(self.knots[k])
        x = self.x.copy()
        lbx, ubx = self.base["lbx"].copy(), self.base["ubx"].copy()
        pin = np.zeros(prob.n_x, bool)

        def set_block(name: str, row: int | slice, value) -> None:
            b = prob.blocks[name]
            idx = np.arange(b.offset, b.offset + int(np.prod(b.shape))).reshape(b.shape)[row]
            x[idx] = value
            pin[idx] = True

        for name, node in (("reference.pos", "base_pos.value"), ("reference.euler", "base_euler.value")):
            set_block(name, slice(None), prob.block_values(self.initial, node))  # pulled back to the first plan
        set_block("reference.weight", slice(None), self.reference_weight)
        for name in _solve.switch_blocks(form):  # the gait timing: held, or free from SWITCH_LEAD_S on
            b = prob.blocks[name]
            idx = np.arange(b.offset, b.offset + int(np.prod(b.shape)))
            held = x[idx] <= tk + SWITCH_LEAD_S if free_timing and to_end else np.ones(len(idx), bool)
            pin[idx[held]] = True
            lbx[idx[~held]] = np.maximum(lbx[idx[~held]], tk + SWITCH_LEAD_S)
        last, span = len(self.knots) - 1, int(round(self.horizon / self.knot_dt))
        kh = last if to_end else min(k + span, last)  # the rejoin knot
        moves = self._keepout_moves(x, tk) if len(self.keepouts) else []
        if to_end and self.sc is self.planned_sc:
            # a keep-out alone: re-plan until KEEPOUT_REJOIN_S after the arm has stepped off each
            # moved foothold onto its next one, and rejoin there (on case1-x the keep-out at 1 s then
            # solves a 5 s problem instead of the 19 s left)
            need = max((until for *_, until in moves), default=tk) + KEEPOUT_REJOIN_S
            kh = min(last, max(k + span, int(np.ceil((need - self.knots[0]) / self.knot_dt - 1e-9))))
        # a replan in free flight (no arm docked, or none in a contact phase, at t_k) runs to the end
        # instead of rejoining: the thrust acts at the body origin, off the whole-robot CoM, so in free
        # flight one thrust both moves and turns the body and cannot take a displaced body back onto
        # the plan's position and attitude at once (case2-approach, rejoining 3 s on: infeasible from a
        # 1 mm offset at 2 and 3 s, and from 3 cm at 3-5 s, where the horizon reaches the first docks
        # at 5.8 s; to the end: solved in 3-8 iterations, 20-25 from a 9 cm offset)
        if not (np.any(state.docked) and self._in_contact(x, tk)):
            kh = last
        th = float(self.knots[kh])
        for name, value, rate in (("base_pos", state.base_pos, state.base_vel),
                                  ("base_euler", state.base_euler, euler_rates(state.base_euler, state.base_omega))):
            self._blend(x, name, k, kh, np.asarray(value, float), np.asarray(rate, float))
            set_block(f"{name}.value", k, value)
            set_block(f"{name}.deriv", k, rate)

        x = self._complete(x, pin)  # the future's lifted samples from the new start
        for i, arm in enumerate(parts.arms):
            switch = self._phase_edges(x, arm)
            j = int(np.clip(np.searchsorted(switch, tk, side="right") - 1, 0, len(arm.timeline.contact) - 1))
            if not arm.timeline.contact[j]:
                continue
            ci = sum(arm.timeline.contact[:j])
            if state.docked[i]:
                foot = np.array(state.ee_pos[i], float)
                foot[2] = float(parts.surface.height(foot[0], foot[1]))
                planned = prob.block_values(x, f"ee.{arm.arm}.contact_pos")[ci]
                if not arm.contact_pos_fixed[ci] and np.linalg.norm(foot - planned) > FOOTHOLD_TOL_M:
                    set_block(f"ee.{arm.arm}.contact_pos", ci, foot)
            else:  # planned contact, no dock: the arm's force falls to zero at its next force nodes
                n = self.sc.gait.polys_per_phase
                s0, s1 = switch[j], switch[j + 1]
                until = min(s1, tk + UNDOCKED_HOLD_S)
                node_t = s0 + (s1 - s0) * np.arange(1, n) / n
                rows = np.nonzero((node_t > tk + 1e-9) & (node_t <= until + 1e-9))[0]
                if len(rows):
                    set_block(f"ee.{arm.arm}.force[{ci}].value", rows, 0.0)
                    set_block(f"ee.{arm.arm}.force[{ci}].deriv", rows, 0.0)

        for name, ci, foot, _ in moves:
            set_block(name, ci, foot)
        for name in ("base_pos", "base_euler"):  # rejoin the running plan there (its value and rate)
            set_block(f"{name}.value", kh, prob.block_values(x, f"{name}.value")[kh])
            set_block(f"{name}.deriv", kh, prob.block_values(x, f"{name}.deriv")[kh])
        times = np.array(self.row_times(x)).ravel()
        drop = (times < tk - 1e-9) | (self.join_rows & (times <= tk + 1e-9)) | (times > th + 1e-9)
        used = np.zeros(prob.n_x, bool)
        used[self.jac_cols[~drop[self.jac_rows]]] = True
        # read at or after the rejoin: kept, so that the plan there stays consistent (a row at the
        # rejoin time reads the running plan's pieces after it; one of its samples left free was
        # moved by the replan and left that row unsatisfiable, ~1e-5: Restoration_Failed); the C2
        # join at the rejoin knot reads the last replanned piece, which stays free
        after = times > th + 1e-9
        if kh < len(self.knots) - 1:
            after |= (times >= th - 1e-9) & ~self.join_rows
        beyond = np.zeros(prob.n_x, bool)
        beyond[self.jac_cols[after[self.jac_rows]]] = True
        pin |= ~used | beyond
        lbx[pin] = ubx[pin] = x[pin]
        free = lbx < ubx
        has_free = np.zeros(prob.n_g, bool)
        has_free[self.jac_rows[free[self.jac_cols]]] = True
        drop |= ~has_free
        rows = np.flatnonzero(~drop)
        lbg, ubg = self._relaxed(x, rows, times, tk)

        warm = (to_end or kh == last) and self.lam is not None
        solver = self._solver(rows, max_iter, warm=warm)
        args = dict(x0=x, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        if warm:
            args.update(lam_x0=self.lam[0], lam_g0=self.lam[1][rows])
        try:
            with heap.kept():
                sol = solver(**args)
        except RuntimeError as e:
            raise SpacecrawlError(f"IPOPT could not run the replan at {tk:.1f} s: "
                                  f"{str(e).strip().splitlines()[-1]}") from None
        st = solver.stats()
        xs = np.array(sol["x"]).ravel()
        success = bool(st.get("success"))
        plan = _solve.sample_plan(form, self.comp, xs)
        solve_s = time.perf_counter() - t0
        status = "solved" if success else str(st.get("return_status"))
        err = float(np.linalg.norm(plan.base_pos[-1] - np.array(self.sc.goal_pos)))
        plan.summary = {"scenario": self.sc.name, "status": status, "replanned_at_s": tk, "solve_time_s": solve_s,
                        "iterations": int(st.get("iter_count", -1)), "cost": float(sol["f"]),
                        "final_base_pos_error_m": err, "duration_s": self.sc.duration}
        if success:
            self.x = xs
            if self.lam is not None:  # the rows it dropped keep the multipliers they had
                self.lam[1][rows] = np.array(sol["lam_g"]).ravel()
                self.lam = (np.array(sol["lam_x"]).ravel(), self.lam[1])
        return ReplanResult(plan, success, status, solve_s, int(st.get("iter_count", -1)), tk, err, int(free.sum()))

    def _relaxed(self, x: np.ndarray, rows: np.ndarray, times: np.ndarray, tk: float) -> tuple[np.ndarray, np.ndarray]:
        """The kept rows' bounds, each inequality that the initial point violates within RELAX_S of
        t_k widened by that violation, fading to none at t_k + RELAX_S: the measured state is where
        the robot is, and the planner's conservative limits (the kinematic box, above all) need not
        hold there (case2-approach after its push: all four arms docked with the body 0.08 rad off,
        the box 4.6 cm out at t_k; 40 iterations and no solution without this)."""
        lbg, ubg = self.base["lbg"][rows].copy(), self.base["ubg"][rows].copy()
        t = times[rows]
        fade = np.clip(1.0 - (t - tk) / RELAX_S, 0.0, 1.0)
        near = (fade > 0) & (lbg < ubg)  # inequalities near t_k
        if near.any():
            g = np.array(self.comp.g_fn(x)).ravel()[rows]
            lbg[near] -= np.maximum(lbg[near] - g[near], 0.0) * fade[near]
            ubg[near] += np.maximum(g[near] - ubg[near], 0.0) * fade[near]
        return lbg, ubg

    def _phase_edges(self, x: np.ndarray, arm: Any) -> np.ndarray:
        """The start of each of `arm`'s phases in x (its switch times), then the maneuver's end."""
        name = f"ee.{arm.arm}.switch"
        sw = np.ravel(self.comp.form.prob.block_values(x, name)) if name in self.comp.form.prob.blocks else []
        return np.concatenate([[0.0], sw, [self.sc.duration]])

    def _in_contact(self, x: np.ndarray, t: float) -> bool:
        """Whether any arm is in a contact phase of the running plan (x's switch times) at t."""
        for arm in self.comp.form.parts.arms:
            edges = self._phase_edges(x, arm)
            if any(on and edges[j] <= t <= edges[j + 1] for j, on in enumerate(arm.timeline.contact)):
                return True
        return False

    def _keepout_moves(self, x: np.ndarray, tk: float) -> list[tuple[str, int, np.ndarray, float]]:
        """Every foothold of a stance phase that starts after tk and lies in a keep-out disc, moved
        out of it: (block name, contact index, new foothold, the time the arm next touches down
        after leaving it: the replan must reach past it)."""
        prob, parts = self.comp.form.prob, self.comp.form.parts
        c, r = self.keepouts[:, :2], self.keepouts[:, 2]
        body_mid = prob.block_values(x, "base_pos.value")[:, :2].mean(0)  # the body's path, roughly
        moves = []
        for arm in parts.arms:
            name = f"ee.{arm.arm}.contact_pos"
            feet = prob.block_values(x, name)
            edges = self._phase_edges(x, arm)
            phases = [j for j, on in enumerate(arm.timeline.contact) if on]
            for ci, (foot, j) in enumerate(zip(feet, phases)):
                if edges[j] <= tk or arm.contact_pos_fixed[ci]:
                    continue
                moved = False
                prev = feet[ci - 1, :2] if ci > 0 else prob.block_values(x, "base_pos.value")[0, :2]
                for centre, radius in zip(c, r):
                    d = foot[:2] - centre
                    if np.linalg.norm(d) >= radius:
                        continue
                    out = _across_step(foot[:2], centre, radius + KEEPOUT_MARGIN_M, foot[:2] - prev,
                                       body_mid - centre)
                    foot, moved = np.array([out[0], out[1], float(parts.surface.height(out[0], out[1]))]), True
                if moved:
                    moves.append((name, ci, foot, float(edges[min(j + 2, len(edges) - 1)])))
        return moves

    # ---------------------------------------------------------------------------------------
    def _blend(self, x: np.ndarray, name: str, k: int, kh: int, value: np.ndarray, rate: np.ndarray) -> None:
        """Shift the running plan's body nodes k..kh by the measured deviation, fading to zero at
        the rejoin knot kh (a cubic with the deviation's value and rate at t_k): an initial point
        whose accelerations stay small, instead of a jump at one knot (measured on case1-x: a 2 cm
        offset gave an initial infeasibility of 12 m/s^2 without it)."""
        prob = self.comp.form.prob
        P = prob.block_values(x, f"{name}.value").copy()
        V = prob.block_values(x, f"{name}.deriv").copy()
        tau = float(self.knots[kh] - self.knots[k])
        s = np.clip((self.knots[k:] - self.knots[k]) / tau, 0.0, 1.0)[:, None]
        dp, dv = value - P[k], rate - V[k]
        h0, h1 = 2 * s ** 3 - 3 * s ** 2 + 1, (s ** 3 - 2 * s ** 2 + s) * tau  # Hermite basis: value, rate at 0
        d0, d1 = (6 * s ** 2 - 6 * s) / tau, 3 * s ** 2 - 4 * s + 1
        P[k:] += h0 * dp + h1 * dv
        V[k:] += d0 * dp + d1 * dv
        for block, vals in ((f"{name}.value", P), (f"{name}.deriv", V)):
            b = prob.blocks[block]
            x[b.offset:b.offset + vals.size] = vals.reshape(-1)

    def _complete(self, x: np.ndarray, pin: np.ndarray) -> np.ndarray:
        """x with the lifted samples recomputed from the other variables (pinned entries kept)."""
        prob = self.comp.form.prob
        done = x.copy()
        if prob.lifted:
            first = prob.blocks[prob.lifted[0][0]].offset
            done[first:] = np.array(self.comp.lift_fn(x)).ravel()
        done[pin] = x[pin]
        return done

    def _solver(self, rows: np.ndarray, max_iter: int = REPLAN_MAX_ITER, warm: bool = False) -> Any:
        """An IPOPT solver for the rows kept, on the compiled derivatives (no differentiation).

        The dropped rows are left out of the NLP, not given infinite bounds: IPOPT keeps a row
        with infinite bounds as an inequality with a slack, and those made the KKT system three
        times the size it needs (case1-x: 7,511 of 8,414 rows dropped; over the 21 replans of an
        impulse, a noise-2x and a latency run, the median solve fell from 0.57 s to 0.28 s, the
        same iterations). The kept rows' g, Jacobian and Hessian are row selections of the compiled
        functions, on the compiled problem's MX symbols (solve.MXProblem): a build takes ~18 ms."""
        d = self.comp.derivatives
        n_g = self.comp.form.prob.n_g
        mx = self.comp.mx
        x, p = mx.x, mx.p
        idx = rows.tolist()
        g, jac = d["jac_g"](x, p)
        jac_g = ca.Function("replan_jac_g", [x, p], [g[idx], jac[idx, :]], ["x", "p"], ["g", "jac_g_x"])
        lam_f, lam = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", len(idx))
        lam_all = ca.MX.zeros(n_g, 1)
        lam_all[idx] = lam
        hess = ca.Function("replan_hess_lag", [x, p, lam_f, lam], [d["hess_lag"](x, p, lam_f, lam_all)],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
        opts = {**_solve.ipopt_options(self.comp.form.scenario, False), **REPLAN_IPOPT, **(WARM_IPOPT if warm else {}),
                "grad_f": d["grad_f"], "jac_g": jac_g, "hess_lag": hess, "ipopt.max_iter": max_iter}
        return mx.solver("spacecrawl_replan", opts, g=mx.g[idx])


def _across_step(foot: np.ndarray, centre: np.ndarray, reach: float, step: np.ndarray,
                 to_body: np.ndarray) -> np.ndarray:
    """foot (x, y) moved across its step (perpendicular to `step`, the move from the arm's previous
    foothold) until it is `reach` from the disc's centre, on the side of the step's line it lies on
    (on the line: away from the body, `to_body` pointing from the centre to the body's path): the
    stride is kept. On case1-x, a keep-out centred on LF's first foothold: moved across, the replan
    rejoined in 2 iterations; moved back towards the previous foothold (a shorter step), 34
    iterations to the end and no rejoin in 60; forward, 38."""
    n = float(np.linalg.norm(step))
    u = step / n if n > 1e-9 else np.array([1.0, 0.0])
    side = np.array([-u[1], u[0]])
    d = foot - centre
    along, across = float(d @ u), float(d @ side)
    if abs(across) < 1e-9:  # on the step's line: away from the body
        sign = -1.0 if float(to_body @ side) > 0 else 1.0
    else:
        sign = float(np.sign(across))
    need = float(np.sqrt(max(reach ** 2 - along ** 2, 0.0)))
    return centre + along * u + sign * max(need, abs(across)) * side


def scenario_of(plan: Plan) -> Scenario:
    """The scenario a plan file was solved from, with the variant its summary records (thrusters,
    pieces per phase, contacts, duration): what a replan re-solves."""
    from spacecrawl.planner.scenario import load_scenario

    s = plan.summary
    if not s.get("scenario"):
        raise SpacecrawlError("the plan's plan.json names no scenario; it cannot be replanned")
    sc = load_scenario(s.get("scenario_source") or s["scenario"])
    sc = sc.with_changes(thrusters=s.get("thrusters"), polys_per_phase=s.get("polys_per_phase"),
                         contacts=s.get("contacts"), duration=s.get("duration_s"), print_level=0)
    goal = s.get("goal_base_pos")
    if goal is not None and not np.allclose(goal, sc.goal_pos, atol=1e-9):
        raise SpacecrawlError(f"scenario {sc.source} has changed since the plan was solved (goal {list(sc.goal_pos)}, "
                              f"the plan's {goal})")
    return sc


def replanner_for(plan: Plan, progress: bool = False) -> Replanner:
    """A Replanner for a plan file: its scenario, warm-started from its stored solution; a plan
    written without one (before 2026-12-15) is solved again first, and must reproduce its cost."""
    sc = scenario_of(plan)
    sol = plan.solution
    if "x" in sol:
        return Replanner(sc, sol["x"], sol.get("lam_x"), sol.get("lam_g"))
    r = _solve.solve(sc, progress=progress)
    want = plan.summary.get("cost")
    if not r.success or (want is not None and abs(r.cost - want) > 0.01 * abs(want)):
        raise SpacecrawlError(f"re-solving {sc.name} for its solver state gave cost {r.cost:.5g} ({r.status}), "
                              f"not the plan's {want}: re-plan it with `spacecrawl plan`")
    return Replanner.from_result(sc, r)
