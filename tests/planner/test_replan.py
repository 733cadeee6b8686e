"""Receding-horizon replanning (planner/replan.py, evaluate/replanning.py): a replan from a
displaced state starts there, is physically valid, rejoins the plan and reaches the goal, without
rebuilding the problem; in the tracking loop it answers a disturbance and leaves an undisturbed run alone."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from test_planner_common import small_scenario, solved

from spacecrawl.planner import formulation
from spacecrawl.planner.checker import check_plan
from spacecrawl.planner.replan import MeasuredState, Replanner

T_REPLAN = 4.0  # s: mid-maneuver of the small scenario (swings between 1.5 and 8.5 s)


@pytest.fixture(scope="module")
def running():
    r = solved(True)
    assert r.success
    return r


def displaced(plan, t: float, dp=(0.01, -0.005, 0.0), dv=(0.01, 0.0, 0.0), de=(0.0, 0.0, 0.01)) -> MeasuredState:
    """The plan's state at t, off it by about the replan trigger's dead band (evaluate/replanning.py)."""
    i = int(round(t * 100))
    return MeasuredState(t, plan.base_pos[i] + dp, plan.base_euler[i] + de, plan.base_vel[i] + dv,
                         plan.base_omega[i], plan.contact[i].copy(), plan.ee_pos[i].copy())


def window(plan, t0: float):
    """The plan from t0 on (the checker reads the replanned part only: the past is not replanned)."""
    i = int(round(t0 * 100))
    p = plan.copy()
    for key in ("t", "base_pos", "base_euler", "base_vel", "base_acc", "base_omega", "thrust_body", "thrusters",
                "ee_pos", "ee_force", "contact"):
        setattr(p, key, getattr(plan, key)[i:])
    return p


def test_replan_from_displaced_state_reaches_the_goal(running, monkeypatch):
    sc = small_scenario()
    rp = Replanner.from_result(sc, running)
    monkeypatch.setattr(formulation, "build", lambda *a, **k: pytest.fail("a replan must not rebuild the problem"))
    st = displaced(running.plan, T_REPLAN)
    r = rp.replan(st)
    assert r.success, r.status
    new, i = r.plan, int(round(T_REPLAN * 100))
    assert np.allclose(new.base_pos[i], st.base_pos, atol=1e-6)  # starts where the robot is
    assert np.allclose(new.base_vel[i], st.base_vel, atol=1e-6)
    assert np.allclose(new.base_euler[i], st.base_euler, atol=1e-6)
    assert np.allclose(new.base_pos[-1], sc.goal_pos, atol=1e-6) and r.predicted_goal_error_m < 1e-6
    j = int(round((r.t_knot + rp.horizon) * 100))  # rejoins the running plan at the horizon
    assert np.allclose(new.base_pos[j:], running.plan.base_pos[j:], atol=1e-6)
    rep = check_plan(window(new, T_REPLAN), formulation.robot_model(sc.robot), clearance=sc.clearance,
                     goal=np.array(sc.goal_pos))
    # the window starts in LF's swing, whose middle the checker cannot place in a cut plan; the
    # swing's height is still checked (swing_above_surface), and its clearance rows are kept
    failed = [c.name for c in rep.checks if not c.passed and c.name != "swing_mid_clearance"]
    assert not failed, rep.text()
    assert r.free_variables < 0.5 * running.n_x  # only the horizon is re-solved


@pytest.mark.slow
def test_a_replan_rejoins_with_a_dock_held_off_its_planned_foothold():
    """A docked arm whose dock holds 3 cm off its planned foothold, in a stance that lasts past the
    rejoin: the replan moves the foothold there and still solves, and after the rejoin the body,
    the pad forces and the thrust are the running plan's. (With the rows at the rejoin time kept
    on free samples, case1-x's replan at 4.0 s ended Restoration_Failed: the moved foothold left
    the angular dynamics there unsatisfiable by ~1e-5.)"""
    from spacecrawl.plan.file import load_plan
    from spacecrawl.planner.replan import replanner_for
    from spacecrawl.planner.solve import sample_plan

    rp = replanner_for(load_plan("tests/data/case1-x"))
    running = sample_plan(rp.comp.form, rp.comp, rp.x)
    t = 4.0
    i, j = int(round(t * 100)), int(round((t + rp.horizon) * 100))
    a = int(np.flatnonzero(running.contact[i:j + 30].all(0))[0])  # docked from t to past the rejoin
    st = displaced(running, t, dp=(0.01, 0.0, 0.0), dv=(0.0, 0.0, 0.0), de=(0.0, 0.0, 0.0))
    ee = st.ee_pos.copy()
    ee[a] += [0.0, -0.03, 0.0]
    r = rp.replan(dataclasses.replace(st, ee_pos=ee))
    assert r.success, r.status
    assert np.allclose(r.plan.ee_pos[i:j, a, :2], ee[a, :2], atol=1e-6)  # the foothold is where the dock holds
    for key in ("base_pos", "base_vel", "ee_force", "thrust_body"):
        assert np.allclose(getattr(r.plan, key)[j:], getattr(running, key)[j:], atol=1e-6), key


def force_nodes(plan, arm: str, t: float, n: int, duration: float) -> np.ndarray:
    """Times of the force nodes of `arm`'s phase at t that lie in (t, t + 1 s] (UNDOCKED_HOLD_S)."""
    sw = np.concatenate([[0.0], plan.switch[arm], [duration]])
    j = int(np.searchsorted(sw, t, side="right") - 1)
    nodes = sw[j] + (sw[j + 1] - sw[j]) * np.arange(1, n) / n
    return nodes[(nodes > t) & (nodes <= t + 1.0)]


def test_an_undocked_arm_pulls_no_force_at_its_next_nodes(running):
    sc = small_scenario()
    rp = Replanner.from_result(sc, running)
    n = sc.gait.polys_per_phase
    # while RF swings (6.65-8.6 s) the other three are docked: one of them may fail and the robot still
    # balances on two arms and the thrusters (with LF swinging and RF undocked it cannot: measured infeasible)
    t = 7.0
    i = int(round(t * 100))
    a = next(a for a in np.flatnonzero(running.plan.contact[i])  # an arm docked now with a force node soon
             if len(force_nodes(running.plan, running.plan.arm_names[a], t, n, sc.duration)))
    st = displaced(running.plan, t, dp=(0, 0, 0), dv=(0, 0, 0), de=(0, 0, 0))
    docked = st.docked.copy()
    docked[a] = False
    r = rp.replan(dataclasses.replace(st, docked=docked))
    assert r.success, r.status
    k = np.rint(force_nodes(r.plan, running.plan.arm_names[a], r.t_knot, n, sc.duration) * 100).astype(int)
    assert np.abs(r.plan.ee_force[k, a]).max() < 1e-6
    assert np.abs(running.plan.ee_force[k, a]).max() > 1e-2  # the running plan pulled on that arm there (microgravity: tens of mN)


@pytest.mark.slow
def test_replanning_in_the_loop_answers_an_impulse_and_leaves_a_clean_run_alone(running):
    from spacecrawl.plan.track import from_planner_plan
    from spacecrawl.evaluate.faults import make_fault
    from spacecrawl.evaluate.replanning import ReplanTrigger
    from spacecrawl.evaluate.runner import run_tracking

    sc = small_scenario()
    rp = Replanner.from_result(sc, running)
    plan = from_planner_plan(running.plan, name="small")
    clean = run_tracking(plan, "impedance", replanner=rp, replan_hz=2.0)
    assert clean.summary["replanning"]["count"] == 0  # on the plan: inside the dead band, nothing to do
    assert clean.summary["replanning"]["checks"] > 10
    # the small crawl's impedance closes the push's deviation fast enough to be the controller's own
    # recovery (no replan with the shipped trigger); without that rule the loop replans and switches
    default = run_tracking(plan, "impedance", replanner=rp, replan_hz=2.0, fault=make_fault("impulse"))
    assert default.summary["replanning"]["count"] == 0
    hit = run_tracking(plan, "impedance", replanner=rp, replan_hz=2.0, fault=make_fault("impulse"),
                       replan_trigger=ReplanTrigger(recovering_s=0.0))
    rec = hit.summary["replanning"]
    switched = [r for r in rec["replans"] if r["switched_at_s"] is not None]
    assert rec["replans"] and all(r["switched_at_s"] is not None or "dropped_at_s" in r or r["status"] != "solved"
                                  for r in rec["replans"]), rec  # each solved replan switched, or was dropped
    planned, dt = hit.series["planned_base_pos"], plan.robot.policy_hz ** -1
    for r in switched:  # the latency is the solve: the switch comes after it
        assert r["status"] == "solved" and r["switched_at_s"] >= r["t_s"] + r["solve_time_s"] - 1e-9
        k = int(round(r["switched_at_s"] / dt))  # and the targets do not jump there
        step_before = np.linalg.norm(planned[k - 1] - planned[k - 2])
        assert np.linalg.norm(planned[k] - planned[k - 1]) <= step_before + 1e-4
    assert rec["solve_time_median_s"] > 0
    assert hit.completed and not hit.summary["body_collision"]
    assert hit.summary["final_base_error_m"] < 0.05


SMALL_TOML = """
duration = 10.0
[start]
base_pos = [0.0, 0.0, 0.65]
[goal]
base_pos = [0.15, 0.0, 0.65]
[gait]
contacts = 2
window = 0.1
[thrusters]
segments = 2
"""


@pytest.mark.slow
def test_track_replan_from_a_plan_file(tmp_path, capsys, monkeypatch):
    """The CLI path: `plan` stores the NLP solution, `track --replan --video` rebuilds the scenario
    from plan.json, replans from the stored solution (no second solve), records it (with the
    simulated latency of --replan-latency) and films it."""
    import json

    from spacecrawl.cli import main
    from spacecrawl.evaluate import commands

    monkeypatch.setattr(commands, "VIDEO_FPS", 5.0)  # 50 frames, not 250: the same path, a fifth of the rendering
    (tmp_path / "small.toml").write_text(SMALL_TOML)
    plan_dir, out = tmp_path / "plan", tmp_path / "track"
    assert main(["plan", str(tmp_path / "small.toml"), "--out", str(plan_dir), "--quiet"]) == 0
    capsys.readouterr()
    rc = main(["track", str(plan_dir), "--controller", "impedance", "--replan", "2", "--replan-latency", "0.2",
               "--no-plots", "--video", "--out", str(out)])
    captured = capsys.readouterr()
    assert "solving" not in captured.out  # the stored solution was used
    rec = json.loads((out / "tracking.json").read_text())["replanning"]  # written before the video
    assert rec["rate_hz"] == 2.0 and rec["checks"] > 10 and rec["count"] == 0  # on the plan
    assert rec["trigger"]["latency_s"] == 0.2  # --replan-latency reaches the trigger
    assert "replanning at 2 Hz: 0 replans" in captured.out or rc != 0
    if rc != 0:  # no offscreen renderer on this machine: the one-line message names the fix
        assert "renderer" in captured.err
        pytest.skip("no offscreen renderer")
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(out / "tracking.mp4"))
    next(reader)
    assert abs(sum(1 for _ in reader) - 10.0 * 5) <= 2  # 10 s at 5 fps, drawn from the targets in force


def test_a_new_goal_replans_to_it_and_a_keepout_moves_the_foothold_out(running):
    """Replanner.set_goal: the replan ends at the new goal (to the end, not a rejoin), with the
    upcoming switch times moved (those within SWITCH_LEAD_S held); set_keepouts: an upcoming
    foothold inside a disc lands outside it, and the replanned part passes the checker."""
    from spacecrawl.planner.replan import SWITCH_LEAD_S
    from spacecrawl.planner.solve import switch_blocks

    sc = small_scenario()
    rp = Replanner.from_result(sc, running)
    prob = rp.comp.form.prob

    def switches(x):
        return np.concatenate([x[prob.blocks[n].offset:prob.blocks[n].offset + int(np.prod(prob.blocks[n].shape))]
                               for n in switch_blocks(rp.comp.form)])

    goal = np.array(sc.goal_pos) + [0.0, 0.05, 0.0]
    rp.set_goal(goal, sc.goal_euler)
    st = displaced(running.plan, T_REPLAN, dp=(0, 0, 0), dv=(0, 0, 0), de=(0, 0, 0))
    before = switches(rp.x)
    r = rp.replan(st, max_iter=100, free_timing=True)
    assert r.success, r.status
    assert np.allclose(r.plan.base_pos[-1], goal, atol=1e-6)
    after, held = switches(rp.x), before <= T_REPLAN + SWITCH_LEAD_S
    assert np.array_equal(after[held], before[held]) and held.any()  # the past and the phase now
    moved = np.abs(after - before)[~held]
    assert moved.max() > 1e-3, moved  # a switch time moved in the replan
    assert after[~held].min() >= T_REPLAN + SWITCH_LEAD_S - 1e-9
    rp.restart()
    assert rp.sc.goal_pos == sc.goal_pos and not rp.to_end  # a new run of the same plan
    # a disc on an arm's next touchdown after T_REPLAN
    plan = running.plan
    i = next(a for a in range(len(plan.arm_names))
             if np.any(~plan.contact[int(T_REPLAN * 100):-1, a] & plan.contact[int(T_REPLAN * 100) + 1:, a]))
    c = plan.contact[:, i]
    down = int(np.flatnonzero(~c[:-1] & c[1:] & (np.arange(len(c) - 1) >= T_REPLAN * 100))[0]) + 1
    centre = plan.ee_pos[down, i, :2]
    rp.set_keepouts(np.array([[*centre, 0.03]]))
    r = rp.replan(st, max_iter=100)
    assert r.success, r.status
    foot = r.plan.ee_pos[min(down + 20, len(plan.t) - 1), i, :2]  # the arm's EE during that stance
    assert np.linalg.norm(foot - centre) >= 0.03
    rep = check_plan(window(r.plan, T_REPLAN), formulation.robot_model(sc.robot), clearance=sc.clearance,
                     goal=np.array(sc.goal_pos))
    failed = [c.name for c in rep.checks if not c.passed and c.name != "swing_mid_clearance"]
    assert not failed, rep.text()


@pytest.mark.slow
def test_a_keepout_replan_rejoins_once_the_arm_has_stepped_past_it():
    """case1-x, a 12 cm keep-out on LF's first touchdown announced 3.5 s ahead (the catalog's): the
    replan moves that foothold out, re-plans until KEEPOUT_REJOIN_S after LF's next touchdown and
    rejoins the running plan there, instead of re-planning the 19 s to the end."""
    from spacecrawl.evaluate.events import next_touchdown, touchdowns
    from spacecrawl.plan.file import load_plan
    from spacecrawl.planner.replan import KEEPOUT_REJOIN_S, replanner_for
    from spacecrawl.planner.solve import sample_plan

    rp = replanner_for(load_plan("tests/data/case1-x"))
    plan = sample_plan(rp.comp.form, rp.comp, rp.x)
    a = plan.arm_names.index("LF")
    downs = touchdowns(plan, a)  # LF's touchdowns (samples)
    t = round(plan.t[downs[0]] - 3.5, 1)
    centre = next_touchdown(plan, "LF", t)
    rp.set_keepouts(np.array([[*centre, 0.12]]))
    r = rp.replan(displaced(plan, t, dp=(0, 0, 0), dv=(0, 0, 0), de=(0, 0, 0)), to_end=True, max_iter=100)
    assert r.success, r.status
    assert np.linalg.norm(r.plan.ee_pos[downs[0] + 30, a, :2] - centre) >= 0.12  # that stance is outside
    j = int(np.ceil((plan.t[downs[1]] + KEEPOUT_REJOIN_S) * 10 - 1e-6)) * 10 + 10  # past the rejoin knot
    assert j < len(plan.t) - 500
    assert np.allclose(r.plan.base_pos[j:], plan.base_pos[j:], atol=1e-6)
    assert np.allclose(r.plan.ee_pos[j:], plan.ee_pos[j:], atol=1e-6)
    assert r.free_variables < 0.6 * rp.comp.form.prob.n_x


def test_a_replan_in_free_flight_runs_to_the_end(running):
    """No arm docked at t_k: the replan does not rejoin (in free flight one thrust both moves and
    turns the body), it re-plans to the goal, and still solves."""
    sc = small_scenario()
    rp = Replanner.from_result(sc, running)
    st = displaced(running.plan, T_REPLAN)
    docked = rp.replan(st)
    rp.restart()
    flying = rp.replan(dataclasses.replace(st, docked=np.zeros_like(st.docked)))
    assert docked.success and flying.success, (docked.status, flying.status)
    j = int(round((docked.t_knot + rp.horizon) * 100))
    assert np.allclose(docked.plan.base_pos[j:], running.plan.base_pos[j:], atol=1e-6)  # rejoined
    assert not np.allclose(flying.plan.base_pos[j:], running.plan.base_pos[j:], atol=1e-4)  # re-planned past it
    assert flying.free_variables > 1.5 * docked.free_variables
    assert np.allclose(flying.plan.base_pos[-1], sc.goal_pos, atol=1e-6)


def test_a_replan_from_a_state_outside_the_planners_limits_solves(running, monkeypatch):
    """The body 5 cm low at 4.0 s breaks the planner's conservative limits where the robot is: the
    replan widens the rows the start violates, fading to their own bounds RELAX_S later, and
    solves; without that it does not (40 iterations). From RELAX_S on every row holds."""
    import spacecrawl.planner.replan as replan_mod

    sc = small_scenario()
    st = displaced(running.plan, T_REPLAN, dp=(0.0, 0.0, -0.05), dv=(0.0, 0.0, 0.0), de=(0.0, 0.0, 0.0))
    rp = Replanner.from_result(sc, running)
    r = rp.replan(st)
    assert r.success, r.status
    g = np.array(rp.comp.g_fn(rp.x)).ravel()
    times = np.array(rp.row_times(rp.x)).ravel()
    later = (times >= r.t_knot + replan_mod.RELAX_S + 1e-9) & (times <= r.t_knot + rp.horizon)
    assert later.sum() > 100
    assert np.maximum(np.maximum(rp.base["lbg"] - g, g - rp.base["ubg"]), 0.0)[later].max() < 1e-6
    monkeypatch.setattr(replan_mod, "RELAX_S", 1e-9)
    rp.restart()
    assert not rp.replan(st).success


def test_a_goal_changed_mid_run_moves_the_plan_from_then_on(running):
    """set_goal(since=t): the running plan keeps its body path and footholds up to t and ends at
    the new goal; the replan from there solves in no more iterations than from a plan moved all
    along (case1-x's 0.3 m at 8 s: 24 -> 5-6 iterations)."""
    sc = small_scenario()
    goal = np.array(sc.goal_pos) + [0.0, 0.05, 0.0]
    st = displaced(running.plan, T_REPLAN, dp=(0, 0, 0), dv=(0, 0, 0), de=(0, 0, 0))
    iterations = {}
    for since in (0.0, T_REPLAN):
        rp = Replanner.from_result(sc, running)
        prob, before = rp.comp.form.prob, rp.x.copy()
        rp.set_goal(goal, sc.goal_euler, since=since)
        P0, P1 = prob.block_values(before, "base_pos.value"), prob.block_values(rp.x, "base_pos.value")
        assert np.allclose(P1[-1], goal, atol=1e-12)
        if since > 0:
            past = rp.knots <= since
            assert np.array_equal(P1[past], P0[past]) and past.sum() > 10
            for arm in rp.comp.form.parts.arms:  # a stance that ended before the change keeps its foothold
                sw = np.concatenate([[0.0], np.ravel(prob.block_values(before, f"ee.{arm.arm}.switch"))])
                ends = np.concatenate([sw[1:], [sc.duration]])[list(arm.timeline.contact)]
                done = ends <= since
                assert np.array_equal(prob.block_values(rp.x, f"ee.{arm.arm}.contact_pos")[done],
                                      prob.block_values(before, f"ee.{arm.arm}.contact_pos")[done])
        r = rp.replan(st, max_iter=100)
        assert r.success, r.status
        iterations[since] = r.iterations
    assert iterations[T_REPLAN] <= iterations[0.0], iterations


def test_a_plan_keeps_the_multipliers_its_replans_to_the_end_start_from(running, tmp_path):
    """A solve's plan carries its multipliers into the plan file; a replan to the end starts IPOPT
    from them (warm), a rejoining one does not; multipliers of another problem are refused."""
    from spacecrawl.errors import SpacecrawlError
    from spacecrawl.plan.file import load_plan, save_plan

    loaded = load_plan(save_plan(running.plan, tmp_path / "plan"))
    assert np.array_equal(loaded.solution["lam_x"], running.lam_x) and len(running.lam_x) == running.n_x
    assert np.array_equal(loaded.solution["lam_g"], running.lam_g) and len(running.lam_g) == running.n_g
    sc = small_scenario()
    rp = Replanner(sc, loaded.solution["x"], loaded.solution["lam_x"], loaded.solution["lam_g"])
    warm = []
    build = rp._solver
    rp._solver = lambda rows, max_iter=40, warm_start=False, **kw: (warm.append(kw.get("warm", warm_start)),
                                                                    build(rows, max_iter, **kw))[1]
    st = displaced(running.plan, T_REPLAN)
    assert rp.replan(st).success and rp.replan(st, to_end=True, max_iter=100).success
    assert warm == [False, True]
    with pytest.raises(SpacecrawlError, match="multipliers do not match"):
        Replanner(sc, running.x, running.lam_x[:-1], running.lam_g)


@pytest.mark.slow
def test_replanning_answers_a_goal_change_and_a_keepout_that_a_plain_run_loses():
    """The short crawl under impedance, the goal +0.1 m in y at 3 s and a 6 cm keep-out on LF's
    next touchdown from 0.5 s: lost without replanning, reached with it (evaluate/events.py)."""
    from spacecrawl.evaluate.events import Events, GoalChange, Keepout
    from spacecrawl.evaluate.runner import run_tracking
    from spacecrawl.plan.file import load_plan
    from spacecrawl.plan.track import load_track_plan
    from spacecrawl.planner.replan import replanner_for

    data = "tests/data/crawl-8s"
    plan = load_track_plan(data)
    events = Events(goal_changes=(GoalChange(3.0, (0.0, 0.1, 0.0)),), keepouts=(Keepout(0.5, 0.06, arm="LF"),))
    plain = run_tracking(plan, "impedance", events=events).summary["events"]
    assert plain["lost"] and plain["final_goal_error_m"] > 0.08 and plain["keepout_docks"]
    from spacecrawl.evaluate.replanning import ReplanTrigger

    # each replan costs 1 s of the run, whatever the machine's load (its solve takes 0.2-0.4 s here)
    res = run_tracking(plan, "impedance", replanner=replanner_for(load_plan(data)), replan_hz=2.0,
                       events=events, replan_trigger=ReplanTrigger(latency_s=1.0))
    e, whys = res.summary["events"], [r["why"] for r in res.summary["replanning"]["replans"]]
    assert not e["lost"] and e["final_goal_error_m"] < 0.05 and e["keepout_docks"] == []
    assert whys[0] == "keep-out" and "goal changed" in whys


class _InstantPlanner:
    """A stand-in replanner: every replan succeeds after `solve_s` and returns the running plan."""

    def __init__(self, plan, solve_s: float = 0.3):
        from types import SimpleNamespace

        self.plan, self.solve_s = plan, solve_s
        self.calls = []  # (state, options) of every replan
        self.sc = SimpleNamespace(disc=SimpleNamespace(dynamics_dt=0.1))
        self.knots = np.arange(0.0, plan.t[-1] + 1e-9, 0.1)

    def restart(self):
        pass

    def replan(self, state, **kw):
        from spacecrawl.planner.replan import ReplanResult

        self.calls.append((state, kw))
        return ReplanResult(plan=self.plan, success=True, status="solved", solve_s=self.solve_s, iterations=3,
                            t_knot=state.t, predicted_goal_error_m=0.0, free_variables=1)


def _state_on(plan, k: int, offset: float, rate: float = 0.0):
    """The robot at plan sample k, its body `offset` metres off in x and moving `rate` m/s faster
    than the plan in x, every planned contact docked."""
    from spacecrawl.control.interface import RobotState
    from spacecrawl.geometry import euler_to_matrix, matrix_to_quat

    q = matrix_to_quat(euler_to_matrix(plan.base_euler[k][None]))
    z = lambda *s: np.zeros((1, *s))  # noqa: E731
    return RobotState(plan.t[k], (plan.base_pos[k] + [offset, 0, 0])[None], q, (plan.base_vel[k] + [rate, 0, 0])[None],
                      plan.base_omega[k][None], z(24), z(24), plan.ee_pos[k][None], z(4, 4),
                      plan.contact[k][None].copy())


def _run_loop(seconds: float, trigger=None, rate: float = 0.0, docked=None):
    """A 2 Hz ReplanLoop over the synthetic crawl at 50 Hz for `seconds`, the body 3 cm off in x
    and `rate` m/s faster; docked(t): whether every arm is docked at t (default: as planned)."""
    from synthetic_plans import crawl_plan

    from spacecrawl.evaluate.replanning import ReplanLoop, ReplanTrigger
    from spacecrawl.robot import load_robot

    plan = crawl_plan(load_robot("reference"))
    loop = ReplanLoop(_InstantPlanner(plan), 2.0, plan, 50.0, trigger or ReplanTrigger())
    sub = loop.current
    for k in range(int(seconds * 50)):
        state = _state_on(sub, k, 0.03, rate)
        if docked is not None:
            state.docked[:] = docked(sub.t[k])
        loop.step(k, float(sub.t[k]), state)
    return loop


@pytest.mark.parametrize("rate, replans", [(0.0, True), (0.01, True), (-0.01, True), (-0.02, False)])
def test_a_deviation_the_controller_is_closing_does_not_replan(rate, replans):
    """3 cm off for 1.3 s: at rest or opening, the second check replans; closing at 1 cm/s (still
    2 cm off a second later: not back in the 2 cm band) too; closing at 2 cm/s (1 cm a second
    later) is the controller's recovery, and no check replans (`recovering_s`)."""
    loop = _run_loop(1.3, rate=rate)
    assert loop.checks >= 2
    assert [r["t_s"] for r in loop.records] == ([pytest.approx(1.0)] if replans else [])


@pytest.mark.parametrize("landing_s, replan_at", [(1.0, 2.5), (0.0, 1.5)])
def test_the_landing_is_left_to_the_controller(landing_s, replan_at):
    """3 cm off throughout, no arm docked until 0.6 s, then every arm: no check replans
    before `landing_s` after the landing; the two checks after it do (0: from the landing on)."""
    from spacecrawl.evaluate.replanning import ReplanTrigger

    loop = _run_loop(2.6, ReplanTrigger(landing_s=landing_s), docked=lambda t: t >= 0.6)  # free until 0.6 s
    assert loop.landed_at == pytest.approx(0.6)
    assert [r["t_s"] for r in loop.records][:1] == [pytest.approx(replan_at)]


@pytest.mark.parametrize("free_flight", [False, True])
def test_a_deviation_in_free_flight_replans_only_when_asked(free_flight):
    """3 cm off with no arm docked: by default no replan (a rejoin is infeasible there and the
    controller holds the approach); with `free_flight`, the second check replans."""
    from spacecrawl.evaluate.replanning import ReplanTrigger

    loop = _run_loop(1.3, ReplanTrigger(free_flight=free_flight), docked=lambda t: False)
    assert loop.checks >= 2
    assert [r["t_s"] for r in loop.records] == ([pytest.approx(1.0)] if free_flight else [])


@pytest.mark.parametrize("off_then, dropped", [(0.0, True), (0.022, True), (0.03, False)])
def test_a_replan_is_dropped_when_the_robot_has_recovered_by_its_switch(off_then, dropped):
    """The replan was anchored at the deviation of its check (here 3 cm, or 5 cm); if by its switch
    the controller has taken the robot back inside the dead band, or closed a fifth of it,
    switching would hand the deviation back to the targets: the replan is dropped."""
    from synthetic_plans import crawl_plan

    from spacecrawl.evaluate.replanning import ReplanLoop, ReplanTrigger
    from spacecrawl.robot import load_robot

    plan = crawl_plan(load_robot("reference"))
    loop = ReplanLoop(_InstantPlanner(plan), 2.0, plan, 50.0, ReplanTrigger(persist_checks=1))
    sub = loop.current
    first = 0.05 if off_then == 0.022 else 0.03
    switched = None
    for k in range(int(0.9 * 50)):  # to just after the first replan's switch
        off = first if k < 30 else off_then  # off until 0.6 s, then the rest of the way
        switched = loop.step(k, float(sub.t[k]), _state_on(sub, k, off)) or switched
    (rec, *_) = loop.records
    assert rec["t_s"] == pytest.approx(0.5) and rec["why"].startswith("position off")
    if dropped:  # the check at 0.5 s replans; its switch at 0.8 s finds the robot recovered
        assert switched is None and rec["dropped_at_s"] == pytest.approx(0.8) and rec["switched_at_s"] is None
        assert loop.summary()["dropped"] >= 1
    else:
        assert switched is not None and rec["switched_at_s"] == pytest.approx(0.8) and "dropped_at_s" not in rec


@pytest.mark.parametrize("off_until_s, replan_at", [(0.7, None), (1.2, 1.0)])
def test_a_deviation_replans_only_when_two_checks_in_a_row_see_it(off_until_s, replan_at):
    """3 cm off from the start: gone by the second check (1.0 s), no replan; still there, the
    second check replans."""
    from synthetic_plans import crawl_plan

    from spacecrawl.evaluate.replanning import ReplanLoop
    from spacecrawl.robot import load_robot

    plan = crawl_plan(load_robot("reference"))
    loop = ReplanLoop(_InstantPlanner(plan), 2.0, plan, 50.0)
    sub = loop.current
    for k in range(int(1.3 * 50)):
        loop.step(k, float(sub.t[k]), _state_on(sub, k, 0.03 if sub.t[k] < off_until_s else 0.0))
    assert loop.checks >= 2
    assert [r["t_s"] for r in loop.records] == ([] if replan_at is None else [pytest.approx(replan_at)])


@pytest.mark.parametrize("lost_dock", [False, True])
def test_a_lost_dock_replans_only_when_asked_and_from_the_plans_own_state(lost_dock):
    """An arm that should be docked and is not, with the body 1 cm off (inside the 2 cm band): by
    default no replan (the controller holds the body; a replan would re-anchor it); with
    `lost_dock`, the second check replans, from the plan's own state, not the 1 cm offset."""
    from synthetic_plans import crawl_plan

    from spacecrawl.evaluate.replanning import ReplanLoop, ReplanTrigger
    from spacecrawl.robot import load_robot

    plan = crawl_plan(load_robot("reference"))
    planner = _InstantPlanner(plan)
    loop = ReplanLoop(planner, 2.0, plan, 50.0, ReplanTrigger(lost_dock=lost_dock))
    sub = loop.current
    K = int(1.3 * 50)
    arm = int(np.flatnonzero(sub.contact[:K].all(0))[0])  # docked in the plan throughout
    for k in range(K):
        state = _state_on(sub, k, 0.01)
        state.docked[0, arm] = False
        loop.step(k, float(sub.t[k]), state)
    if not lost_dock:
        assert loop.checks >= 2 and loop.records == []
        return
    (rec,) = loop.records
    assert rec["why"] == f"undocked {sub.arm_names[arm]}" and rec["t_s"] == pytest.approx(1.0)
    (state, options), = planner.calls
    k = int(round(1.0 * 50))
    np.testing.assert_allclose(state.base_pos, sub.base_pos[k], atol=1e-12)
    assert not state.docked[arm] and options.get("to_end") is False
