"""Physics of the simulator: mass, momentum conservation, thrust, docking, step convergence."""

import numpy as np
import pytest

from spacecrawl.sim.engine import BatchSim

LIFT = 1.5  # m: raise the robot so nothing touches the surface (free flight)


def free_sim(desc, n=1, lift=LIFT):
    sim = BatchSim(desc, n_envs=n, n_threads=1)
    q = sim.q_nominal.copy()
    q[2] += lift
    sim.reset(qpos=np.tile(q, (n, 1)))
    return sim


def arm_wave(sim, t):
    """Vigorous joint targets: every joint swings 0.35 rad at 0.5-1 Hz with its own phase."""
    q0 = sim.q_nominal[sim.arm_qadr]
    k = np.arange(q0.size)
    return (q0 + 0.35 * np.sin(2 * np.pi * (0.5 + 0.5 * (k % 3) / 2) * t + k))[None, :]


def test_total_mass_is_250kg(robot):
    sim = BatchSim(robot, n_threads=1)
    assert sim.model.body_mass.sum() == pytest.approx(250.0, abs=1e-9)


def test_internal_arm_motion_does_not_move_the_centre_of_mass(robot):
    sim = free_sim(robot)
    sim.step(arm_wave(sim, 0.0), np.zeros((1, 3)))
    c0 = sim.com[0]
    base0 = sim.base_pos[0]
    for k in range(1, 250):  # 5 s
        ev = sim.step(arm_wave(sim, k * sim.dt), np.zeros((1, 3)))
        assert not ev.body_collision[0]
    assert np.linalg.norm(sim.base_pos[0] - base0) > 0.01, "the arms should really move the body"
    assert np.linalg.norm(sim.com[0] - c0) < 1e-3


def test_constant_thrust_changes_com_velocity_by_impulse_over_mass(robot):
    sim = free_sim(robot)
    q = sim.joint_pos
    for _ in range(50):  # 1 s at +10 N along body x
        sim.step(q, np.array([[10.0, 0.0, 0.0]]))
    # com_vel is read one physics substep behind: compare with the impulse delivered by then
    expected = 10.0 * (1.0 - robot.timestep) / 250.0
    assert sim.com_vel[0, 0] == pytest.approx(expected, rel=0.01)
    assert abs(sim.com_vel[0, 1]) < 1e-3 * expected and abs(sim.com_vel[0, 2]) < 1e-2 * expected


def test_thrust_beyond_limit_is_clipped(robot):
    sim = free_sim(robot)
    q = sim.joint_pos
    for _ in range(50):
        sim.step(q, np.array([[500.0, -500.0, 0.0]]))
    fx, fy = robot.thrust_max[0], robot.thrust_max[3]
    assert sim.com_vel[0, 0] == pytest.approx(fx * (1 - robot.timestep) / 250.0, rel=0.01)
    assert sim.com_vel[0, 1] == pytest.approx(-fy * (1 - robot.timestep) / 250.0, rel=0.01)


def docked_sim(desc):
    sim = BatchSim(desc, n_threads=1)
    sim.reset(docked=np.ones((1, desc.n_arms), bool))
    assert sim.docked.all()
    return sim


def test_docked_end_effectors_hold_under_thrust_below_breakaway(robot):
    sim = docked_sim(robot)
    q, p0 = sim.joint_pos, sim.ee_pos[0]
    for _ in range(100):  # 2 s of full lateral + main thrust
        ev = sim.step(q, np.array([[20.0, 20.0, 40.0]]), np.ones((1, 4), bool))
        assert not ev.dock_broken.any()
    assert sim.docked.all()
    assert np.linalg.norm(sim.ee_pos[0] - p0, axis=-1).max() < 1e-3
    assert sim.dock_force_norm().max() > 1.0  # the docks really carry the load


def test_dock_breaks_away_above_its_force_limit(robot):
    weak = robot.with_changes(break_force=3.0)  # below the ~6 N each dock carries at 20 N thrust
    sim = docked_sim(weak)
    q = sim.joint_pos
    broke = np.zeros(4, bool)
    for _ in range(50):
        broke |= sim.step(q, np.array([[20.0, 0.0, 0.0]]), np.ones((1, 4), bool)).dock_broken[0]
    assert broke.any()
    assert not sim.docked[0][broke].any()
    # a broken dock does not silently re-grab while the command stays 'dock'
    sim.step(q, np.zeros((1, 3)), np.ones((1, 4), bool))
    assert not sim.docked[0][broke].any()


def test_release_frees_the_end_effector(robot):
    sim = docked_sim(robot)
    q, p0 = sim.joint_pos, sim.ee_pos[0]
    ev = sim.step(q, np.zeros((1, 3)), np.zeros((1, 4), bool))
    assert ev.dock_released[0].all() and not sim.docked.any()
    for _ in range(50):
        sim.step(q, np.array([[0.0, 0.0, 40.0]]), np.zeros((1, 4), bool))
    assert (sim.ee_pos[0, :, 2] - p0[:, 2]).min() > 0.02  # the whole robot lifted off


def test_dock_out_of_capture_range_does_not_engage(robot):
    sim = free_sim(robot, lift=robot.capture_distance + 0.01)
    ev = sim.step(sim.joint_pos, np.zeros((1, 3)), np.ones((1, 4), bool))
    assert not ev.dock_engaged.any() and not sim.docked.any()
    near = free_sim(robot, lift=0.5 * robot.capture_distance)
    ev = near.step(near.joint_pos, np.zeros((1, 3)), np.ones((1, 4), bool))
    assert ev.dock_engaged.all() and near.docked.all()


def test_three_arm_robot_builds_and_simulates():
    from spacecrawl.robot import load_robot
    desc = load_robot("three_arm")
    sim = BatchSim(desc, n_envs=2, n_threads=1)
    assert sim.model.body_mass.sum() == pytest.approx(250.0)
    sim.reset(docked=np.ones((2, 3), bool))
    for _ in range(25):
        ev = sim.step(sim.joint_pos, np.array([[5.0, 0, 0], [0, 5.0, 0]]), np.ones((2, 3), bool))
    assert sim.ee_pos.shape == (2, 3, 3) and sim.docked.all() and not ev.body_collision.any()
    assert np.isfinite(sim.qpos).all()


def run_maneuver(desc, seconds=5.0):
    sim = free_sim(desc)
    traj = []
    for k in range(int(seconds * desc.policy_hz)):
        thrust = np.array([[8.0 * np.sin(0.7 * k * sim.dt), 5.0, -3.0]])
        sim.step(arm_wave(sim, k * sim.dt), thrust)
        traj.append(sim.base_pos[0])
    return np.array(traj)


def test_halving_the_physics_step_changes_a_5s_body_trajectory_by_under_1mm(robot):
    coarse = run_maneuver(robot)
    fine = run_maneuver(robot.with_changes(timestep=robot.timestep / 2))
    assert np.linalg.norm(coarse[-1] - coarse[0]) > 0.05  # the body really travels
    assert np.linalg.norm(coarse - fine, axis=1).max() < 1e-3


def test_orbital_perturbations_are_off_by_default_and_act_when_on(robot):
    assert not robot.orbit_enabled
    on = BatchSim(robot.with_changes(orbit_enabled=True), n_threads=1)
    q = on.q_nominal.copy()
    q[2] += LIFT
    qvel = np.zeros(on.model.nv)
    qvel[2] = 0.1  # moving radially: CW Coriolis term pushes along-track
    on.reset(qpos=q[None], qvel=qvel[None])
    on.step(on.joint_pos, np.zeros((1, 3)))
    assert abs(on._xfrc[0, on.body_id, 0]) > 0  # along-track force from the radial velocity


def test_no_capture_beyond_the_plate_edge(robot):
    """A plate has edges: pads hovering within capture distance dock only where the plate is under
    them (here the plate ends at x = 0, between the rear and the front pads)."""
    from spacecrawl.surface import FlatSurface

    plate = FlatSurface(extent=(0.5, 2.0))
    plate.center = (-0.5, 0.0)  # covers x in [-1, 0]
    sim = BatchSim(robot, plate, n_envs=1, n_threads=1)
    q = sim.q_nominal.copy()
    q[2] += 0.5 * robot.capture_distance
    sim.reset(qpos=q[None])
    x = sim.ee_pos[0, :, 0]
    assert (x < 0).any() and (x > 0).any()
    ev = sim.step(sim.joint_pos, np.zeros((1, 3)), np.ones((1, robot.n_arms), bool))
    assert np.array_equal(ev.dock_engaged[0], x < 0)
