"""Each reward term at a state whose value is known by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spacecrawl.learn import rewards as R
from spacecrawl.learn.rewards import DEFAULT_WEIGHTS as PAPER_REWARD_WEIGHTS

EPS = 1e-5
DT = 0.02


def inputs(**kw) -> R.RewardInputs:
    n, z, d = 2, 4, 24
    base = dict(body_pos_err=np.zeros(n), body_rot_err=np.zeros(n), ee_pos_err=np.zeros((n, z)),
                ee_rot_err=np.zeros((n, z)), joint_vel=np.zeros((n, d)), joint_torque=np.zeros((n, d)),
                joint_acc=np.zeros((n, d)), base_lin_acc=np.zeros((n, 3)), base_ang_acc=np.zeros((n, 3)),
                joint_target=np.zeros((n, d)), prev_joint_target=np.zeros((n, d)), thrust=np.zeros((n, 3)),
                link_contacts=np.zeros(n, int), body_collision=np.zeros(n, bool), dock_broken=np.zeros((n, z), bool),
                dock_engaged=np.zeros((n, z), bool), action=np.zeros((n, d + 3)), n_arms=z, epsilon=EPS, dt=DT)
    base.update(kw)
    return R.RewardInputs(**base)


def test_zero_tracking_error_gives_the_largest_task_reward():
    w = dict(PAPER_REWARD_WEIGHTS)
    total0, terms0 = R.compute(inputs(), w, DT)
    assert terms0["body_pos"][0] == pytest.approx(20.0 * DT * -math.log(EPS))
    assert terms0["ee_pos"][0] == pytest.approx(15.0 * DT * 4 * -math.log(EPS))
    task = lambda t: t["body_pos"] + t["body_rot"] + t["ee_pos"] + t["ee_rot"]  # noqa: E731
    for err in (1e-4, 1e-2, 0.3):
        _, t = R.compute(inputs(body_pos_err=np.full(2, err), body_rot_err=np.full(2, err),
                                ee_pos_err=np.full((2, 4), err), ee_rot_err=np.full((2, 4), err)), w, DT)
        assert (task(t) < task(terms0)).all()
    # The log shape: each decade of error costs the same reward (fine-grained near zero).
    _, a = R.compute(inputs(body_pos_err=np.full(2, 0.01)), w, DT)
    _, b = R.compute(inputs(body_pos_err=np.full(2, 0.1)), w, DT)
    assert a["body_pos"][0] - b["body_pos"][0] == pytest.approx(20.0 * DT * math.log(10), rel=1e-3)


def test_regularization_terms_hand_values():
    qd = np.zeros((2, 24))
    tau = np.zeros((2, 24))
    qd[:, 0], tau[:, 0] = 2.0, 3.0  # arm 0: power 6
    qd[:, 7], tau[:, 7] = 1.0, -1.0  # arm 1: power -1
    r = inputs(joint_vel=qd, joint_torque=tau, joint_acc=np.full((2, 24), 2.0),
               base_lin_acc=np.tile([3.0, 4.0, 0.0], (2, 1)), base_ang_acc=np.tile([0.0, 0.0, 1.0], (2, 1)),
               joint_target=np.full((2, 24), 0.1), thrust=np.tile([0.0, 6.0, 8.0], (2, 1)))
    assert R.joint_power(r)[0] == pytest.approx(36.0 + 1.0)
    assert R.joint_acc(r)[0] == pytest.approx(24 * 4.0)
    assert R.body_acc(r)[0] == pytest.approx(5.0 + 1.0)
    assert R.action_rate(r)[0] == pytest.approx(24 * 0.01)
    assert R.thrust(r)[0] == pytest.approx(10.0)
    _, t = R.compute(r, dict(PAPER_REWARD_WEIGHTS), DT)
    assert t["thrust"][0] == pytest.approx(-1e-2 * DT * 10.0)
    assert all((t[k] <= 0).all() for k in ("joint_power", "joint_acc", "body_acc", "action_rate", "thrust"))


def test_penalties():
    r = inputs(link_contacts=np.array([3, 0]), body_collision=np.array([True, False]),
               dock_broken=np.array([[True, True, False, False], [False] * 4]))
    w = dict(PAPER_REWARD_WEIGHTS, dock_break=-20.0)
    _, t = R.compute(r, w, DT)
    np.testing.assert_allclose(t["link_contact"], [-1.0 * DT * 3, 0.0])
    np.testing.assert_allclose(t["body_collision"], [-200.0 * DT, 0.0])
    np.testing.assert_allclose(t["dock_break"], [-20.0 * DT * 2, 0.0])


def test_landing_is_paid_once_per_engagement_per_metre():
    err = np.array([[0.004, 0.01, 0.0, 0.0], [0.003, 0.0, 0.0, 0.0]])
    engaged = np.array([[True, False, False, False], [False] * 4])  # env 0, arm 0 docks 4 mm off
    _, t = R.compute(inputs(ee_pos_err=err, dock_engaged=engaged), dict(PAPER_REWARD_WEIGHTS, landing=-1e4), DT)
    np.testing.assert_allclose(t["landing"], [-1e4 * 0.004, 0.0])  # independent of dt; env 1 did not dock


def test_action_norm_prices_the_residual():
    a = np.zeros((2, 27))
    a[0, :2] = [1.0, -2.0]
    _, t = R.compute(inputs(action=a), dict(PAPER_REWARD_WEIGHTS, action_norm=-0.1), DT)
    np.testing.assert_allclose(t["action_norm"], [-0.1 * DT * 5.0, 0.0])


def test_reward_clip_bounds_only_the_named_terms():
    qd, tau = np.zeros((2, 24)), np.zeros((2, 24))
    qd[0, 0], tau[0, 0] = 100.0, 50.0  # a spike: power 5000, squared 2.5e7
    qd[1, 0], tau[1, 0] = 0.1, 1.0  # ordinary: squared power 0.01
    err = np.full((2, 4), 0.01)
    engaged = np.array([[True, False, False, False], [False] * 4])
    r = inputs(joint_vel=qd, joint_torque=tau, ee_pos_err=err, dock_engaged=engaged)
    w = dict(PAPER_REWARD_WEIGHTS, landing=-5000.0)
    total, raw = R.compute(r, w, DT)
    clipped_total, t = R.compute(r, w, DT, {"joint_power": 0.5, "landing": 25.0})
    assert raw["joint_power"][0] == pytest.approx(-2.5e-2 * DT * 2.5e7) and t["joint_power"][0] == pytest.approx(-0.5)
    assert t["joint_power"][1] == pytest.approx(raw["joint_power"][1])  # under the bound: unchanged
    assert raw["landing"][0] == pytest.approx(-50.0) and t["landing"][0] == pytest.approx(-25.0)
    np.testing.assert_allclose(t["ee_pos"], raw["ee_pos"])  # not named: unbounded
    assert clipped_total[0] == pytest.approx(sum(v[0] for v in t.values()))


def test_zero_weight_terms_are_skipped_and_every_term_is_named():
    _, t = R.compute(inputs(), dict(PAPER_REWARD_WEIGHTS), DT)
    assert "dock_break" not in t  # weight 0 in the paper's table
    assert set(R.TERMS) == set(PAPER_REWARD_WEIGHTS)


def test_curriculum_grows_the_body_range_only_on_small_errors():
    from spacecrawl.learn.config import CurriculumConfig
    from spacecrawl.learn.curriculum import BodyRangeCurriculum

    c = BodyRangeCurriculum(CurriculumConfig(start=0.0, step=0.1, error_threshold=0.05, min_episodes=4), 0.25)
    assert not c.observe(np.full(3, 0.01))  # too few episodes to judge
    assert c.observe(np.full(1, 0.01)) and c.body_range == pytest.approx(0.1)
    assert not c.observe(np.full(4, 0.08)) and c.body_range == pytest.approx(0.1)
    c.observe(np.full(4, 0.0))
    c.observe(np.full(4, 0.0))
    assert c.body_range == pytest.approx(0.25)  # capped at the generator's ceiling
