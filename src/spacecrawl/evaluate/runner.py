"""The tracking harness: play a plan in the full-dynamics simulator under a controller.

One harness for every controller (diff IK, impedance, the learned policy): the plan is subsampled
to the policy rate (100 Hz -> 50 Hz, as the paper deploys it), the robot starts in the plan's
initial pose with the arms that the plan has in contact docked, and at every control step the
controller gets the state and the plan at the current time t_k and returns joint targets, thrust
and dock commands (which follow the plan's contact flags). The state after the step is compared
with the plan at t_(k+1). `Controller.reset(sim, plan)` receives the plan already subsampled to the
control rate (a `TrackPlan`). Controllers are looked up by name in evaluate/controllers.py.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from spacecrawl.control.initial_pose import initial_poses
from spacecrawl.geometry import matrix_to_euler, quat_to_matrix
from spacecrawl.control.interface import Controller, RobotState
from spacecrawl.errors import SpacecrawlError
from spacecrawl.evaluate.controllers import make_controller
from spacecrawl.evaluate.events import EventLog, Events
from spacecrawl.control import randomize as rnd
from spacecrawl.evaluate.faults import Fault
from spacecrawl.evaluate.metrics import tracking_errors
from spacecrawl.plan.bank import PlanBank
from spacecrawl.plan.track import TrackPlan
from spacecrawl.robot.kinematics import ArmKinematics
from spacecrawl.sim.engine import BatchSim, SimModel

if TYPE_CHECKING:
    from spacecrawl.evaluate.replanning import ReplanTrigger
    from spacecrawl.planner.replan import Replanner

# the plan series the harness records as "planned_*" (those of the plan in force, under replanning)
PLANNED = ("base_pos", "base_euler", "ee_pos", "contact", "thrust_body")
# the pad sensor reads the robot on the surface (a body pressed down reads -z); the plan's ee_force
# convention is the surface on the robot
DOCK_FORCE_SIGN = -1.0

@dataclass
class TrackingResult:
    controller: str
    plan: str
    seed: int
    randomized: bool
    completed: bool  # False: the run stopped early because the simulation state became non-finite
    arm_names: tuple[str, ...]
    series: dict[str, np.ndarray] = field(default_factory=dict)  # planned_*, achieved_*, commands, events
    summary: dict = field(default_factory=dict)  # the tracking.json content


def pad_forces(sim: BatchSim) -> np.ndarray:
    """(N, zeta, 3) N: the force on each robot through each pad, target frame (the plan's ee_force
    convention: the surface on the robot)."""
    return DOCK_FORCE_SIGN * np.einsum("naij,naj->nai", quat_to_matrix(sim.ee_quat), sim.dock_force)


# ---------------------------------------------------------------------- initial pose
def initial_pose(sim: BatchSim, plans: list[TrackPlan], perts: list[rnd.RunPerturbation]
                 ) -> tuple[np.ndarray, np.ndarray]:
    """(N, nq) qpos and (N, zeta) docked flags: each plan's t=0 pose plus its run's perturbation
    (control/initial_pose.py), one robot per plan."""
    kin = ArmKinematics(sim.model, sim.desc)
    first = lambda key: np.stack([getattr(p, key)[0] for p in plans])  # noqa: E731
    qpos, docked, ok, res = initial_poses(kin, sim.q_nominal, sim.arm_qadr, sim.surface, first("base_pos"),
                                          first("base_euler"), first("ee_pos"), first("contact"),
                                          np.stack([np.asarray(q.base_offset, float) for q in perts]),
                                          np.stack([np.asarray(q.joint_offset, float) for q in perts]))
    if not ok.all():
        b = int(np.argmin(ok))
        i = int(np.argmax(res[b]))
        raise SpacecrawlError(f"{plans[b].name}: arm {sim.desc.arm_names[i]} cannot reach its planned initial EE "
                              f"position from the initial body pose (IK residual {res[b, i]:.3f})")
    return qpos, docked


# ---------------------------------------------------------------------- the run
def run_tracking(plan: TrackPlan, controller: str | Controller = "diffik", seed: int = 0,
                 randomize: bool | rnd.Randomization = False, n_threads: int = 1,
                 sim_model: SimModel | None = None, fault: Fault | None = None,
                 replanner: "Replanner | None" = None, replan_hz: float = 2.0,
                 replan_trigger: "ReplanTrigger | None" = None, events: Events | None = None) -> TrackingResult:
    """Track `plan` with one simulated robot; returns the series and the tracking.json summary.
    sim_model: how to step the physics (default: the evaluation model, the robot config's).
    fault: one of evaluate/faults.py's faults, injected into the run (default: none).
    events: goal changes and keep-out zones during the run (evaluate/events.py).
    replanner: re-solve the rest of the maneuver at replan_hz from the observed state
    (evaluate/replanning.py); the errors are then measured against the plan in force at each step."""
    return run_tracking_batch([plan], controller, seed, randomize, n_threads, sim_model, fault, replanner,
                              replan_hz, replan_trigger, events)[0]


def run_tracking_batch(plans: list[TrackPlan], controller: str | Controller = "diffik", seed: int = 0,
                       randomize: bool | rnd.Randomization = False, n_threads: int = 1,
                       sim_model: SimModel | None = None, fault: Fault | None = None,
                       replanner: "Replanner | None" = None, replan_hz: float = 2.0,
                       replan_trigger: "ReplanTrigger | None" = None,
                       events: Events | None = None) -> list[TrackingResult]:
    """Track every plan at once, one simulated robot each, in one batched simulation and one
    controller call per step; the results are each plan's own run (a plan that ends before the
    longest holds its last sample, and its errors stop at its end). The plans share a robot and a
    surface. A fault, a replanner, events or a randomization that changes the robot's mass take one plan."""
    for plan in plans:
        plan.validate()
    if not plans:
        raise SpacecrawlError("run_tracking_batch needs at least one plan")
    N = len(plans)
    desc, surface = plans[0].robot, plans[0].surface
    if N > 1:
        if fault is not None or replanner is not None or events:
            raise SpacecrawlError("a fault, a replanner or events act on one run: track one plan")
        if any(p.robot != desc or p.surface != surface for p in plans):
            raise SpacecrawlError("plans tracked in one batch must share their robot and surface")
    ctrl = make_controller(controller) if isinstance(controller, str) else controller
    fault = fault or Fault()
    rng = np.random.default_rng(seed)
    spec = fault.noise(rnd.PAPER_A3 if randomize is True else (randomize or None))
    perts = [rnd.draw(rng, desc.n_arms * desc.n_joints, spec,
                      np.tile(np.asarray(desc.nominal_joints, float), desc.n_arms)) for _ in plans]
    if N > 1 and spec is not None:  # each run's mass (the robot) and noise stream are its own
        raise SpacecrawlError("randomized runs take one plan at a time")
    subs = [p.subsampled(desc.policy_hz) for p in plans]
    lengths = np.array([s.n_samples for s in subs])
    K, zeta, nq_arm = int(lengths.max()), desc.n_arms, desc.n_arms * desc.n_joints
    fault.setup(subs[0])

    sim = BatchSim(desc, surface, n_envs=N, n_threads=n_threads, model=sim_model,
                   model_edit=lambda m: fault.edit_model(m, desc))
    qpos, docked0 = initial_pose(sim, subs, perts)
    mass = perts[0].mass_scale * fault.system_mass_scale()  # one run when randomized (above)
    if mass != 1.0:  # the controller keeps the nominal mass (sim/engine.py `scale_mass`)
        sim.scale_mass(mass)
    sim.reset(qpos=qpos, docked=docked0)
    delay = fault.latency_steps(desc.policy_hz)
    pending: list = []
    applied_offset = qpos[:, 0:3] - np.stack([s.base_pos[0] for s in subs])

    rec = {k: np.full((K, N) + shape, np.nan) for k, shape in (
        ("achieved_base_pos", (3,)), ("achieved_base_quat", (4,)), ("achieved_ee_pos", (zeta, 3)),
        ("joint_pos", (nq_arm,)), ("dock_force_norm", (zeta,)), ("dock_force", (zeta, 3)), ("qpos", (sim.model.nq,)))}
    rec["docked"] = np.zeros((K, N, zeta), bool)
    # per step (K - 1 of them): the commands sent and the events they caused
    steps = {"cmd_joint_targets": np.full((K - 1, N, nq_arm), np.nan), "cmd_thrust": np.full((K - 1, N, 3), np.nan),
             **{key: np.zeros((K - 1, N, zeta), bool) for key in ("cmd_dock", "dock_engaged", "dock_released",
                                                                 "dock_broken")},
             "body_collision": np.zeros((K - 1, N), bool)}

    def record(k: int) -> bool:
        rec["achieved_base_pos"][k] = sim.base_pos
        rec["achieved_base_quat"][k] = sim.base_quat
        rec["achieved_ee_pos"][k] = sim.ee_pos
        rec["joint_pos"][k] = sim.joint_pos
        rec["dock_force_norm"][k] = sim.dock_force_norm()
        rec["dock_force"][k] = pad_forces(sim)
        rec["qpos"][k] = sim.qpos
        rec["docked"][k] = sim.docked
        return bool(np.all(np.isfinite(sim.qpos)))

    bank = PlanBank(subs)
    ok = record(0)
    ctrl.reset(sim, subs[0] if N == 1 else bank)
    loop = None
    if replanner is not None:  # imported on use: the planner (CasADi) is needed only to replan
        from spacecrawl.evaluate.replanning import ReplanLoop, ReplanTrigger

        loop = ReplanLoop(replanner, replan_hz, plans[0], desc.policy_hz, replan_trigger or ReplanTrigger())
    log = EventLog.on(events, subs[0]) if events else None
    if log is not None and loop is not None:  # the replans answer the events
        loop.events = log
    in_force = subs  # the plans in force; a replan's plan keeps the earlier samples of the one it replaces
    plan_ids, t_grid = np.arange(N), subs[int(np.argmax(lengths))].t
    n_done = 0
    wall0 = time.perf_counter()
    for k in range(K - 1):
        t = float(t_grid[k])
        state = perts[0].observe(RobotState.from_sim(sim, t), rng)
        new = loop.step(k, t, state) if loop is not None else None
        if new is not None:  # a replan takes effect: the rest of the run tracks it
            in_force, bank = [new], PlanBank(new)
            ctrl.switch_plan(new)
        cmd = ctrl.act(state, bank.targets(plan_ids, np.full(N, k)))
        if delay:  # the command computed `delay` steps ago reaches the robot now (the first one is held)
            pending.append(cmd)
            cmd = pending.pop(0) if len(pending) > delay else pending[0]
        fault.before_step(sim, t)
        ev = sim.step(cmd.joint_targets, cmd.thrust, cmd.dock, cmd.joint_torque)
        for key, v in (("cmd_joint_targets", cmd.joint_targets), ("cmd_thrust", cmd.thrust), ("cmd_dock", cmd.dock),
                       ("dock_engaged", ev.dock_engaged), ("dock_released", ev.dock_released),
                       ("dock_broken", ev.dock_broken), ("body_collision", ev.body_collision)):
            steps[key][k] = v
        ok = record(k + 1)
        if log is not None:
            log.after_step(float(t_grid[k + 1]), np.asarray(ev.dock_engaged)[0], np.asarray(sim.ee_pos)[0])
        n_done = k + 1
        if not ok:
            break
    wall = time.perf_counter() - wall0
    name = getattr(ctrl, "name", type(ctrl).__name__)
    peak = sim.docks.peak_force.max(-1).values.cpu().numpy()  # (N,) over each run's arms
    return [_result(b, plans[b], in_force[b], subs[b], min(n_done + 1, int(lengths[b])), int(lengths[b]), rec,
                    steps, applied_offset[b],
                    perts[b], name, desc, float(peak[b]), sim.dt, wall, fault, loop, seed, spec, log)
            for b in range(N)]


def _result(b: int, plan: TrackPlan, in_force: TrackPlan, sub: TrackPlan, n: int, K: int, rec: dict, steps: dict,
            applied_offset, pert, name: str, desc,
            peak_force: float, dt: float, wall: float, fault: Fault, loop, seed: int, spec,
            log: EventLog | None = None) -> TrackingResult:
    """Run b's series and summary: its first K samples (n of them hold data)."""
    r = {key: v[:K, b] for key, v in rec.items()}
    ach_R = quat_to_matrix(r["achieved_base_quat"][:n])
    series = {
        "t": sub.t, **{f"planned_{key}": getattr(in_force, key) for key in PLANNED},
        **r, "achieved_base_euler": np.vstack([matrix_to_euler(ach_R), np.full((K - n, 3), np.nan)]),
        **{key: v[:K - 1, b] for key, v in steps.items()},
        "initial_base_offset": applied_offset, "mass_scale": np.array(pert.mass_scale),
    }
    errs = tracking_errors(desc.arm_names, in_force.base_pos[:n], r["achieved_base_pos"][:n], in_force.ee_pos[:n],
                           r["achieved_ee_pos"][:n], in_force.base_euler[:n], r["achieved_base_quat"][:n])
    summary = {
        "controller": name, "plan": plan.name, **errs,
        "body_collision": bool(series["body_collision"].any()), "dock_breakaways": int(series["dock_broken"].sum()),
        "final_base_error_m": float(np.linalg.norm(r["achieved_base_pos"][n - 1] - in_force.base_pos[n - 1])),
        "peak_dock_force_N": peak_force, "sim_time_s": float((n - 1) * dt), "wall_time_s": float(wall),
    }
    if fault.name != "none":
        summary["fault"] = fault.name
    if loop is not None:
        summary["replanning"] = loop.summary()
    if log is not None:  # the goal in force is the original plan's last pose moved by the changes
        summary["events"] = log.summary(float(sub.t[n - 1]), r["achieved_base_pos"][n - 1], sub.base_pos[-1],
                                        float(sub.base_euler[-1, 2]))
    return TrackingResult(controller=name, plan=plan.name, seed=seed, randomized=spec is not None,
                          completed=n == K and bool(np.isfinite(r["qpos"][n - 1]).all()), arm_names=desc.arm_names,
                          series=series, summary=summary)
