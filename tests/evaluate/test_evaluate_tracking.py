"""The tracking harness: a perfectly tracked plan gives ~zero error, the gait is followed, runs are
reproducible per seed, and a 3-arm robot tracks with the same code."""

import numpy as np
import pytest

from spacecrawl.control.interface import Command
from spacecrawl.errors import SpacecrawlError
from spacecrawl.evaluate.controllers import CONTROLLERS, make_controller, register_controller
from spacecrawl.evaluate.runner import run_tracking
from spacecrawl.robot import load_robot
from synthetic_plans import crawl_plan, recorded_plan

POLICY_DT = 0.02


@pytest.fixture(scope="module")
def robot():
    return load_robot("reference")


@pytest.fixture(scope="module")
def plan(robot):
    return crawl_plan(robot)


class Replay:
    """Sends back, step by step, the commands a previous run sent."""

    name = "replay"

    def __init__(self, series):
        self.q, self.thrust, self.dock = series["cmd_joint_targets"], series["cmd_thrust"], series["cmd_dock"]

    def reset(self, sim, plan):
        self.k = 0

    def act(self, state, targets):
        k = int(round(float(np.asarray(targets.t).ravel()[0]) / POLICY_DT))
        assert k == self.k, "targets must arrive once per control step, in order"
        self.k += 1
        return Command(self.q[k][None], self.thrust[k][None], self.dock[k][None])


@pytest.fixture(scope="module")
def diffik_run(plan):
    return run_tracking(plan, "diffik")


@pytest.mark.slow
def test_perfectly_tracked_plan_gives_near_zero_error(plan, diffik_run):
    # the run's own states become the plan (upsampled to 100 Hz); replaying its commands from the
    # plan's initial pose must reproduce it: this pins down time alignment, subsampling and the start
    target = recorded_plan(diffik_run, plan)
    assert target.dt == pytest.approx(0.01)
    res = run_tracking(target, Replay(diffik_run.series))
    s = res.summary
    assert res.completed and s["sim_time_s"] == pytest.approx(plan.t[-1])
    for body in ("base",) + plan.arm_names:
        assert s["mean_error_m"][body] < 1e-4, body
        assert s["max_error_m"][body] < 1e-3, body
    assert s["mean_orientation_error_rad"] < 1e-4
    # ... while the original run had real errors, so the check above is not vacuous
    assert max(diffik_run.summary["max_error_m"].values()) > 1e-2


def _edges(flags):
    starts = np.nonzero(~flags[:-1] & flags[1:])[0] + 1
    ends = np.nonzero(flags[:-1] & ~flags[1:])[0] + 1
    return starts, ends


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["diffik", "impedance"])
def test_harness_follows_the_gait(plan, diffik_run, controller):
    res = diffik_run if controller == "diffik" else run_tracking(plan, controller)
    s, summ = res.series, res.summary
    assert not summ["body_collision"] and summ["dock_breakaways"] == 0
    contact = s["planned_contact"]
    for i, arm in enumerate(plan.arm_names):
        starts, ends = _edges(contact[:, i])
        assert len(starts) == len(ends) == 1  # one swing per arm in the crawl
        # release exactly at the swing start (the command of step k acts during step k)
        np.testing.assert_array_equal(np.nonzero(s["dock_released"][:, i])[0], ends, err_msg=arm)
        # engage at the contact start, once the EE has reached its touchdown point (at most 0.5 s later)
        eng = np.nonzero(s["dock_engaged"][:, i])[0]
        assert len(eng) == 1, arm
        assert starts[0] - 1 <= eng[0] <= starts[0] + int(0.5 / POLICY_DT), (arm, eng, starts)
        # docked through every planned contact phase after touchdown, free through the swing
        assert s["docked"][: ends[0], i].all() and not s["docked"][ends[0] + 1: starts[0], i].any()
        assert s["docked"][eng[0] + 1:, i].all()
    # the crawl moved the body 0.2 m and it followed
    assert s["achieved_base_pos"][-1, 0] == pytest.approx(0.2, abs=0.02)


@pytest.mark.slow
def test_impedance_tracks_better_than_diffik(plan, diffik_run):
    imp = run_tracking(plan, "impedance").summary["mean_error_m"]
    dik = diffik_run.summary["mean_error_m"]
    assert np.mean(list(imp.values())) < np.mean(list(dik.values()))


@pytest.mark.slow
def test_randomized_runs_are_reproducible_per_seed(plan):
    a = run_tracking(plan, "impedance", seed=3, randomize=True)
    b = run_tracking(plan, "impedance", seed=3, randomize=True)
    c = run_tracking(plan, "impedance", seed=4, randomize=True)
    assert a.randomized and a.completed
    np.testing.assert_array_equal(a.series["achieved_base_pos"], b.series["achieved_base_pos"])
    assert not np.allclose(a.series["achieved_base_pos"][0], c.series["achieved_base_pos"][0])
    # the initial body offset (up to 0.2 m per axis) is recovered by the end
    assert np.linalg.norm(a.series["achieved_base_pos"][-1] - plan.base_pos[-1]) < 0.05
    assert not a.summary["body_collision"]


@pytest.mark.slow
def test_three_arm_robot_tracks_with_the_same_harness():
    desc = load_robot("three_arm")
    plan = crawl_plan(desc, T=5.0, dx=0.1)
    res = run_tracking(plan, "impedance")
    s = res.summary
    assert res.completed and set(s["mean_error_m"]) == {"base", *desc.arm_names}
    assert not s["body_collision"] and s["dock_breakaways"] == 0
    assert s["mean_error_m"]["base"] < 0.02


def test_controller_registry():
    assert {"diffik", "impedance"} <= set(CONTROLLERS)
    with pytest.raises(SpacecrawlError, match="unknown controller"):
        make_controller("nope")
    register_controller("replay-test", lambda: Replay({"cmd_joint_targets": None, "cmd_thrust": None,
                                                       "cmd_dock": None}))
    try:
        assert make_controller("replay-test").name == "replay"
    finally:
        CONTROLLERS.pop("replay-test")


def test_bad_plans_are_one_line_errors(plan):
    from dataclasses import replace

    bad = replace(plan, base_pos=plan.base_pos.copy())
    bad.base_pos[5, 1] = np.nan
    with pytest.raises(SpacecrawlError, match="NaN"):
        run_tracking(bad, "diffik")
    with pytest.raises(SpacecrawlError, match="shape"):
        run_tracking(replace(plan, ee_pos=plan.ee_pos[:, :2]), "diffik")
    with pytest.raises(SpacecrawlError, match="does not divide"):
        replace(plan, t=plan.t * 0.7).subsampled(50.0)


def test_pad_forces_are_the_surface_pushing_back_on_a_robot_thrust_into_it(plan):
    """Thrust pressing a docked robot down: the recorded pad forces on the robot point up and
    hold the thrust (the plan's ee_force convention)."""
    from spacecrawl.control import randomize as rnd
    from spacecrawl.evaluate.runner import initial_pose, pad_forces
    from spacecrawl.sim.engine import BatchSim

    sub = plan.subsampled(plan.robot.policy_hz)
    sim = BatchSim(plan.robot, plan.surface, n_envs=1)
    nominal = np.tile(np.asarray(plan.robot.nominal_joints, float), plan.robot.n_arms)
    qpos, docked = initial_pose(sim, [sub], [rnd.draw(np.random.default_rng(0), nominal.size, None, nominal)])
    sim.reset(qpos=qpos, docked=np.ones_like(docked))
    push = np.array([[0.0, 0.0, -3.0]])  # N, body frame; the body starts level
    for _ in range(50):
        sim.step(sim.joint_pos, push, np.ones_like(docked), None)
    f = pad_forces(sim)[0]
    assert np.all(f[:, 2] > 0)
    assert f.sum(0)[2] == pytest.approx(3.0, rel=0.35)
