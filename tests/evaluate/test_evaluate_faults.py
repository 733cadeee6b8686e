"""Each fault of the catalog changes the simulation as its name says, and `spacecrawl faults` writes
the table of what the controller survived."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from spacecrawl.control.interface import Command
from spacecrawl.evaluate import faults as F
from spacecrawl.sim.engine import BatchSim

DATA = Path(__file__).parents[1] / "data" / "case1-x"


def _hover(robot, lift=1.5, **kw):
    sim = BatchSim(robot, n_envs=1, n_threads=1, **kw)
    q = sim.q_nominal.copy()
    q[2] += lift
    sim.reset(qpos=q[None])
    return sim


def _step(sim, thrust=(0.0, 0.0, 0.0), dock=None, torque=None):
    return sim.step(sim.joint_pos, np.array([thrust], float), dock, torque)


def test_dead_thruster_delivers_nothing(robot):
    sim = _hover(robot)
    F.ThrusterDead().before_step(sim, 0.0)
    _step(sim, (10.0, 5.0, 0.0))
    f = sim.thruster_forces[0]
    assert f[0] == 0.0 and np.isclose(f[2], 5.0)  # +x dead, +y untouched


def test_stuck_thruster_fires_only_in_its_window(robot):
    sim, fault = _hover(robot), F.ThrusterStuck()
    fault.before_step(sim, fault.start_s + 0.5)
    _step(sim)
    assert np.isclose(sim.thruster_forces[0, 0], fault.share * sim.thrust_max[0])
    fault.before_step(sim, fault.start_s + fault.duration_s + 0.1)
    _step(sim)
    assert sim.thruster_forces[0, 0] == 0.0


def test_impulse_changes_momentum_by_30_Ns(robot):
    sim, fault = _hover(robot), F.Impulse()
    fault.at_s = 0.0
    mass = float(sim.model.body_mass.sum())
    p0 = mass * sim.com_vel[0].copy()
    t = 0.0
    while t < F.IMPULSE_STEP_S + 2 * sim.dt:
        fault.before_step(sim, t)
        _step(sim)
        t += sim.dt
    dp = mass * sim.com_vel[0] - p0
    assert np.allclose(dp, [0.0, fault.impulse_Ns, 0.0], atol=0.3)


def test_impulse_lands_in_a_swing():
    from spacecrawl.plan.track import load_track_plan
    plan = load_track_plan(DATA)
    fault = F.Impulse()
    fault.setup(plan)
    k = int(np.searchsorted(plan.t, fault.at_s))
    assert not plan.contact[k].all()


def test_blocked_dock_does_not_engage(robot):
    sim = _hover(robot, lift=0.5 * robot.capture_distance)
    fault = F.DockNoEngage()
    fault.touchdown_s = 1.0
    fault.before_step(sim, 1.0)
    ev = _step(sim, dock=np.ones((1, robot.n_arms), bool))
    lf = robot.arm_names.index("LF")
    assert not ev.dock_engaged[0, lf] and ev.dock_engaged[0, np.arange(robot.n_arms) != lf].all()


def test_weak_dock_breaks_at_50N_and_only_that_arm():
    from spacecrawl.sim.docking import DockState
    docks = DockState(1, 4, 0.01, 300.0)
    docks.docked[:] = True

    class S:  # what before_step reads
        pass
    s = S()
    s.docks, s.desc = docks, type("D", (), {"arm_names": ("LF", "LH", "RF", "RH")})()
    F.DockWeak().before_step(s, 0.0)
    broken = docks.check_break(np.array([[60.0, 60.0, 60.0, 60.0]]))
    assert broken[0].tolist() == [True, False, False, False]


def test_mass_error_is_hidden_from_the_controller(robot):
    """The +20 % reaches the simulated body as a config of that total mass builds it (mass and
    inertia), while the model the controllers copy keeps the nominal mass."""
    from spacecrawl.robot.model_builder import build_model
    from spacecrawl.sim.engine import BatchSim

    fault = F.MassError()
    assert fault.system_mass_scale() == 1.2 and F.Fault().system_mass_scale() == 1.0
    sim = BatchSim(robot, n_envs=2, n_threads=1)
    sim.scale_mass(np.array([fault.system_mass_scale(), 1.0]))
    heavy = build_model(robot.with_changes(total_mass=1.2 * robot.total_mass), sim.surface)
    mass, inertia = sim.model_field("body_mass").numpy(), sim.model_field("body_inertia").numpy()
    np.testing.assert_allclose(mass[0], heavy.body_mass, rtol=1e-12)
    np.testing.assert_allclose(inertia[0], heavy.body_inertia, rtol=1e-12)
    np.testing.assert_allclose(mass[1], sim.model.body_mass, rtol=0)  # the other world is nominal
    assert np.isclose(sim.model.body_mass.sum(), build_model(robot, sim.surface).body_mass.sum())
    assert np.isclose(mass[0].sum() - mass[1].sum(), 0.2 * robot.total_mass)
    assert sim.body_mass_scale[1] == 1.0 and sim.body_mass_scale[0] > 1.2  # the body carries the change


def test_noise_2x_doubles_the_A3_noise_only():
    from spacecrawl.control.randomize import NoiseConfig
    spec = F.Noise2x().noise(None)
    assert np.isclose(spec.noise.base_pos, 2 * NoiseConfig().base_pos)
    assert np.isclose(spec.noise.joint_vel, 2 * NoiseConfig().joint_vel)
    assert spec.mass == 0.0 and spec.init_joint == 0.0 and tuple(spec.init_body_pos) == (0.0, 0.0, 0.0)


def test_weak_arm_halves_its_torque_limits(robot):
    fault = F.WeakArm()
    sim = _hover(robot, model_edit=lambda m: fault.edit_model(m, robot))
    lf = robot.arm_names.index("LF")
    lim = sim.torque_limit.reshape(robot.n_arms, robot.n_joints)
    full = np.array([j.torque_limit for j in robot.joints])
    assert np.allclose(lim[lf], 0.5 * full) and np.allclose(np.delete(lim, lf, 0), full)
    _step(sim, torque=np.full((1, sim.n_arm_dof), 1e4))  # feed-forward torque is held within the limit
    applied = sim._qfrc[0, sim.arm_vadr].reshape(robot.n_arms, robot.n_joints)
    assert np.allclose(applied[lf], 0.5 * full)


class _Counter:
    """A controller whose thrust command is its step count (to see which command arrives when)."""
    name = "counter"

    def reset(self, sim, plan):
        self.k, self.q = 0, sim.joint_pos.copy()

    def act(self, state, targets):
        cmd = Command(self.q.copy(), np.array([[float(self.k), 0.0, 0.0]]), np.array(state.docked, bool))
        self.k += 1
        return cmd


def test_latency_delivers_commands_two_steps_late():
    from spacecrawl.plan.track import load_track_plan
    from spacecrawl.evaluate.runner import run_tracking
    plan = load_track_plan(DATA)
    short = plan._sliced(slice(0, 60))
    res = run_tracking(short, _Counter(), fault=F.Latency())
    sent = res.series["cmd_thrust"][:, 0]
    assert F.Latency().latency_steps(plan.robot.policy_hz) == 2
    assert np.array_equal(sent[:8], [0, 0, 0, 1, 2, 3, 4, 5])


@pytest.mark.slow
def test_faults_command_writes_the_table(tmp_path, capsys):
    """The command on a short crawl (the catalog reads its fault times from the plan)."""
    from spacecrawl.cli import main
    rc = main(["faults", str(DATA.parent / "crawl-8s"), "--controller", "impedance", "--faults", "thruster-dead", "impulse",
               "--out", str(tmp_path)])
    assert rc == 0
    doc = json.loads((tmp_path / "faults.json").read_text())
    names = [r["name"] for r in doc["faults"]]
    assert names == ["none", "thruster-dead", "impulse"]
    assert all(isinstance(r["survived"], bool) for r in doc["faults"])
    assert "| impulse |" in (tmp_path / "faults.md").read_text()


def test_unknown_fault_is_one_line(tmp_path, capsys):
    from spacecrawl.cli import main
    rc = main(["faults", str(DATA), "--faults", "gremlins", "--out", str(tmp_path / "f")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc != 0 and len(err) == 1 and "gremlins" in err[0] and not (tmp_path / "f").exists()


@pytest.mark.parametrize("name", list(F.FAULTS))
def test_every_fault_is_named_and_described(name):
    f = F.make_fault(name)
    assert f.name == name and len(f.description) > 10


def test_the_changes_catalog_sets_its_events_and_disturbances_from_the_plan():
    """goal-change: +0.3 m in y at 8 s; keepout: on LF's first touchdown, 3.5 s ahead of it;
    push-approach: halfway to the first touchdown; dock-lost: LF blocked from its touchdown on."""
    from spacecrawl.plan.track import load_track_plan

    plan = load_track_plan(DATA)
    td_lf = F.first_touchdown(plan, "LF")
    assert set(F.CATALOGS["changes"]) == {"goal-change", "keepout", "push-approach", "dock-lost"}
    g = F.make_fault("goal-change").events(plan).goal_changes[0]
    assert g.t == 8.0 and g.move == (0.0, 0.3, 0.0)
    k = F.make_fault("keepout").events(plan).keepouts[0]
    assert k.arm == "LF" and k.t == pytest.approx(td_lf - 3.5) and k.radius == 0.12
    push = F.make_fault("push-approach")
    push.setup(plan)
    assert push.at_s == pytest.approx(0.5 * F.first_touchdown(plan))
    lost = F.make_fault("dock-lost")
    lost.setup(plan)
    assert lost.touchdown_s == pytest.approx(td_lf) and lost.window_s[1] == float("inf")


def test_a_catalog_row_under_an_event_is_lost_when_the_goal_in_force_is_missed(two_crawls):
    from spacecrawl.evaluate.fault_catalog import run_catalog

    rows = run_catalog(two_crawls[0], "impedance", ["goal-change"])
    none, moved = rows
    assert none["survived"] and "final_goal_error_m" not in none
    assert not moved["survived"] and moved["final_goal_error_m"] == pytest.approx(0.3, abs=0.03)
    assert moved["final_base_error_m"] <= 0.05  # the plan itself was tracked: the event is what is missed


def test_a_catalog_row_counts_the_late_replans():
    """faults.json's row carries the replanning record's count of replans slower than a period."""
    from types import SimpleNamespace
    from spacecrawl.evaluate.fault_catalog import fault_row

    replans = [{"solve_time_s": s} for s in (0.2, 0.7, 1.3)]
    summary = {"replanning": {"count": 3, "failures": 0, "late": 2, "solve_time_median_s": 0.7,
                              "solve_time_max_s": 1.3, "replans": replans},
               "body_collision": False, "final_base_error_m": 0.002, "mean_error_m": {"base": 0.005},
               "max_error_m": {"base": 0.01}, "dock_breakaways": 0, "peak_dock_force_N": 30.0}
    series = {"dock_broken": np.zeros((3, 4), bool), "docked": np.ones((4, 4), bool)}
    row = fault_row(F.Fault(), SimpleNamespace(summary=summary, series=series, completed=True))
    assert row["replans"] == 3 and row["replan_late"] == 2 and row["replan_solve_times_s"] == [0.2, 0.7, 1.3]
