"""The batched controllers: N robots, each at its own plan, time and dock state, get exactly the
commands that each would get from the same controller driving it alone."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from spacecrawl.control.diffik import DiffIKController
from spacecrawl.control.docking import DockGateOptions
from spacecrawl.control.impedance import ImpedanceController
from spacecrawl.control.initial_pose import initial_poses
from spacecrawl.control.interface import RobotState
from spacecrawl.control.lead import LeadImpedanceController, LeadOptions
from spacecrawl.plan.bank import PlanBank
from spacecrawl.plan.track import load_track_plan
from spacecrawl.robot.kinematics import ArmKinematics
from spacecrawl.sim.engine import BatchSim
from synthetic_plans import crawl_plan

PLAN = Path(__file__).parents[1] / "data" / "case1-x"
LEAD = LeadOptions(lead_base_s=0.06, lead_ee_s=0.02, hover_taper=0.3, gate=DockGateOptions(tolerance=0.005, settle=2e-4))
CONTROLLERS = {"diffik": DiffIKController, "impedance": ImpedanceController,
               "lead": lambda: LeadImpedanceController(LEAD)}


@pytest.fixture(scope="module")
def bank():
    case = load_track_plan(PLAN)
    case = case.subsampled(case.robot.policy_hz)
    crawl = crawl_plan(case.robot, T=4.0, dx=0.1).subsampled(case.robot.policy_hz)
    return PlanBank([case, crawl])


def _state(sim: BatchSim, rows, t) -> RobotState:
    s = RobotState.from_sim(sim, 0.0)
    return RobotState(t[rows], *(getattr(s, f)[rows] for f in ("base_pos", "base_quat", "base_lin_vel",
                                                               "base_ang_vel", "joint_pos", "joint_vel",
                                                               "ee_pos", "ee_quat", "docked")))


@pytest.mark.slow
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_batched_controller_equals_each_robot_alone(bank, name):
    desc, surface = bank.plans[0].robot, bank.plans[0].surface
    plan_id, k0 = np.array([0, 1, 0]), np.array([0, 37, 260])  # three robots, two plans, three times
    sim = BatchSim(desc, surface, n_envs=3, n_threads=1)
    g = {k: bank.gather(k, plan_id, k0) for k in ("base_pos", "base_euler", "ee_pos", "contact")}
    qpos, docked, ok, _ = initial_poses(ArmKinematics(sim.model, desc), sim.q_nominal, sim.arm_qadr, surface,
                                        g["base_pos"], g["base_euler"], g["ee_pos"], g["contact"],
                                        np.zeros((3, 3)), np.zeros((3, sim.n_arm_dof)))
    assert ok.all()
    sim.reset(qpos=qpos, docked=docked)
    batched = CONTROLLERS[name]()
    batched.reset(sim, bank)
    alone = []
    for e in range(3):  # each robot's own controller, reset on a one-robot simulator in its pose
        one = BatchSim(desc, surface, n_envs=1, n_threads=1)
        one.reset(qpos=qpos[e:e + 1], docked=docked[e:e + 1])
        c = CONTROLLERS[name]()
        c.reset(one, bank)
        alone.append(c)
    engaged = 0
    for step in range(60):
        k = k0 + step
        targets = bank.targets(plan_id, k)
        state = _state(sim, slice(None), targets.t)
        cmd = batched.act(state, targets)
        for e in range(3):
            ref = alone[e].act(_state(sim, slice(e, e + 1), targets.t), bank.targets(plan_id[e:e + 1], k[e:e + 1]))
            np.testing.assert_allclose(cmd.joint_targets[e], ref.joint_targets[0], rtol=0, atol=1e-12)
            np.testing.assert_allclose(cmd.thrust[e], ref.thrust[0], rtol=0, atol=1e-9)
            np.testing.assert_array_equal(cmd.dock[e], ref.dock[0])
            if cmd.joint_torque is not None:
                np.testing.assert_allclose(cmd.joint_torque[e], ref.joint_torque[0], rtol=0, atol=1e-9)
        ev = sim.step(cmd.joint_targets, cmd.thrust, cmd.dock, cmd.joint_torque)
        engaged += int(ev.dock_engaged.sum() + ev.dock_released.sum())
    # the robots did different things: the check is not over identical inputs
    assert np.ptp(sim.base_pos[:, 0]) > 0.05
    assert engaged > 0  # and docks changed on the way (the crawl robot swings an arm in this span)


def test_reset_envs_restarts_one_robot_only(bank):
    """A training episode's end: restarting robot 1 leaves robots 0 and 2 as they were."""
    desc, surface = bank.plans[0].robot, bank.plans[0].surface
    sim = BatchSim(desc, surface, n_envs=3, n_threads=1)
    ctrl = DiffIKController()
    ctrl.reset(sim, bank)
    q_before = ctrl.q_des.clone()
    ctrl.q_des += 0.01
    ctrl.reset_envs(np.array([1]), sim.joint_pos[[1]])
    assert np.allclose(ctrl.q_des[1].numpy(), q_before[1].numpy())
    assert np.allclose(ctrl.q_des[[0, 2]].numpy(), q_before[[0, 2]].numpy() + 0.01)
