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


# ---------------------------------------------------------------------- initial pose
def initial_pose(sim: BatchSim, plan: TrackPlan, pert: rnd.RunPerturbation) -> tuple[np.ndarray, np.ndarray]:
    """qpos and docked flags of the plan's t=0 pose plus the run's perturbation (control/initial_pose.py)."""
    kin = ArmKinematics(sim.model, sim.desc)
    qpos, docked, ok, res = initial_poses(kin, sim.q_nominal, sim.arm_qadr, sim.surface, plan.base_pos[:1],
                                          plan.base_euler[:1], plan.ee_pos[:1], plan.contact[:1],
                                          np.asarray(pert.base_offset, float)[None],
                                          np.asarray(pert.joint_offset, float)[None])
    if not ok[0]:
        i = int(np.argmax(res[0]))
        raise SpacecrawlError(f"arm {sim.desc.arm_names[i]} cannot reach its planned initial EE position "
                              f"from the initial body pose (IK residual {res[0, i]:.3f})")
    return qpos[0], docked[0]


# ---------------------------------------------------------------------- the run
def run_tracking(plan: TrackPlan, controller: str | Controller = "diffik", seed: int = 0,
                 randomize: bool | rnd.Randomization = False, n_threads: int = 1,
                 sim_model: SimModel | None = None, fault: Fault | None = None,
                 replanner: "Replanner | None" = None, replan_hz: float = 2.0,
                 replan_trigger: "ReplanTrigger | None" = None) -> TrackingResult:
    """Track `plan` with one simulated robot; returns the series and the tracking.json summary.
    sim_model: how to step the physics (default: the evaluation model, the robot config's).
    fault: one of evaluate/faults.py's faults, injected into the run (default: none).
    replanner: re-solve the rest of the maneuver at replan_hz from the observed state
    (evaluate/replanning.py); the errors are then measured against the plan in force at each step."""
    plan.validate()
    ctrl = make_controller(controller) if isinstance(controller, str) else controller
    fault = fault or Fault()
    rng = np.random.default_rng(seed)
    spec = fault.noise(rnd.PAPER_A3 if randomize is True else (randomize or None))
    desc0 = plan.robot
    pert = rnd.draw(rng, desc0.n_arms * desc0.n_joints, spec,
                    np.tile(np.asarray(desc0.nominal_joints, float), desc0.n_arms))
    known = pert.robot(desc0)  # what the controller is told, unless the fault hides a change
    desc = fault.robot(known)
    sub = plan.subsampled(desc.policy_hz)
    K, zeta = sub.n_samples, desc.n_arms
    fault.setup(sub)

    sim = BatchSim(desc, plan.surface, n_envs=1, n_threads=n_threads, model=sim_model,
                   model_edit=lambda m: fault.edit_model(m, desc))
    qpos, docked0 = initial_pose(sim, sub, pert)
    sim.reset(qpos=qpos[None], docked=docked0[None])
    told = fault.controller_robot(known)
    ctrl_sim = sim
    if told is not None:  # the controller's model of the robot is the nominal one
        ctrl_sim = BatchSim(told, plan.surface, n_envs=1, n_threads=n_threads, model=sim_model)
        ctrl_sim.reset(qpos=qpos[None], docked=docked0[None])
    delay = fault.latency_steps(desc.policy_hz)
    pending: list = []
    applied_offset = qpos[0:3] - sub.base_pos[0]

    rec = {k: np.full((K,) + s, np.nan) for k, s in (
        ("achieved_base_pos", (3,)), ("achieved_base_quat", (4,)), ("achieved_ee_pos", (zeta, 3)),
        ("joint_pos", (desc.n_arms * desc.n_joints,)), ("dock_force_norm", (zeta,)),
        ("qpos", (sim.model.nq,)))}
    docked = np.zeros((K, zeta), bool)
    cmd_q = np.full((K - 1, desc.n_arms * desc.n_joints), np.nan)
    cmd_thrust = np.full((K - 1, 3), np.nan)
    cmd_dock = np.zeros((K - 1, zeta), bool)
    engaged, released, broken = (np.zeros((K - 1, zeta), bool) for _ in range(3))
    collision = np.zeros(K - 1, bool)

    def record(k: int) -> bool:
        rec["achieved_base_pos"][k] = sim.base_pos[0]
        rec["achieved_base_quat"][k] = sim.base_quat[0]
        rec["achieved_ee_pos"][k] = sim.ee_pos[0]
        rec["joint_pos"][k] = sim.joint_pos[0]
        rec["dock_force_norm"][k] = sim.dock_force_norm()[0]
        rec["qpos"][k] = sim.qpos[0]
        docked[k] = sim.docked[0]
        return bool(np.all(np.isfinite(sim.qpos)))

    ok = record(0)
    ctrl.reset(ctrl_sim, sub)
    bank = PlanBank(sub)
    loop = None
    if replanner is not None:  # imported on use: the planner (CasADi) is needed only to replan
        from spacecrawl.evaluate.replanning import ReplanLoop, ReplanTrigger

        loop = ReplanLoop(replanner, replan_hz, plan, desc.policy_hz, replan_trigger or ReplanTrigger())
    in_force = sub  # the plan in force; a replan's plan keeps the earlier samples of the one it replaces
    n_done = 0
    wall0 = time.perf_counter()
    for k in range(K - 1):
        state = pert.observe(RobotState.from_sim(sim, float(sub.t[k])), rng)
        new = loop.step(k, float(sub.t[k]), state) if loop is not None else None
        if new is not None:  # a replan takes effect: the rest of the run tracks it
            in_force, bank = new, PlanBank(new)
            ctrl.switch_plan(new)
        cmd = ctrl.act(state, bank.targets(np.zeros(1, int), np.full(1, k)))
        if delay:  # the command computed `delay` steps ago reaches the robot now (the first one is held)
            pending.append(cmd)
            cmd = pending.pop(0) if len(pending) > delay else pending[0]
        fault.before_step(sim, float(sub.t[k]))
        ev = sim.step(cmd.joint_targets, cmd.thrust, cmd.dock, cmd.joint_torque)
        cmd_q[k], cmd_thrust[k], cmd_dock[k] = cmd.joint_targets[0], cmd.thrust[0], cmd.dock[0]
        engaged[k], released[k], broken[k] = ev.dock_engaged[0], ev.dock_released[0], ev.dock_broken[0]
        collision[k] = ev.body_collision[0]
        ok = record(k + 1)
        n_done = k + 1
        if not ok:
            break
    wall = time.perf_counter() - wall0

    n = n_done + 1  # samples t_0 .. t_n_done hold data
    name = getattr(ctrl, "name", type(ctrl).__name__)
    ach_R = quat_to_matrix(rec["achieved_base_quat"][:n])
    series = {
        "t": sub.t, **{f"planned_{key}": getattr(in_force, key) for key in PLANNED},
        **rec, "achieved_base_euler": np.vstack([matrix_to_euler(ach_R), np.full((K - n, 3), np.nan)]),
        "docked": docked, "cmd_joint_targets": cmd_q, "cmd_thrust": cmd_thrust, "cmd_dock": cmd_dock,
        "initial_base_offset": applied_offset, "mass_scale": np.array(pert.mass_scale),
        "dock_engaged": engaged, "dock_released": released, "dock_broken": broken, "body_collision": collision,
    }
    errs = tracking_errors(desc.arm_names, in_force.base_pos[:n], rec["achieved_base_pos"][:n],
                           in_force.ee_pos[:n], rec["achieved_ee_pos"][:n], in_force.base_euler[:n],
                           rec["achieved_base_quat"][:n])
    summary = {
        "controller": name, "plan": plan.name, **errs,
        "body_collision": bool(collision.any()), "dock_breakaways": int(broken.sum()),
        "final_base_error_m": float(np.linalg.norm(rec["achieved_base_pos"][n - 1] - in_force.base_pos[n - 1])),
        "peak_dock_force_N": float(sim.docks.peak_force.max()),
        "sim_time_s": float(n_done * sim.dt), "wall_time_s": float(wall),
    }
    if fault.name != "none":
        summary["fault"] = fault.name
    if loop is not None:
        summary["replanning"] = loop.summary()
    return TrackingResult(controller=name, plan=plan.name, seed=seed, randomized=spec is not None,
                          completed=n_done == K - 1 and ok, arm_names=desc.arm_names, series=series,
                          summary=summary)
