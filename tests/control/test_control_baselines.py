"""The classical baselines' parts: arm IK, the diff-IK hold, the impedance model terms, the dock gate."""

import mujoco
import numpy as np
import pytest
import torch

from spacecrawl.robot.kinematics import ArmKinematics, IKWeights
from spacecrawl.control.diffik import DiffIKController
from spacecrawl.control.docking import DockGate, DockGateOptions
from spacecrawl.control.impedance import ImpedanceController, ImpedanceOptions
from spacecrawl.control.interface import RobotState
from spacecrawl.robot import load_robot
from spacecrawl.sim.engine import BatchSim
from synthetic_plans import crawl_plan


@pytest.fixture(scope="module")
def desc():
    return load_robot("reference")


class _Kin:
    """The batched kinematics on one robot, flat (zeta*n,) joints in NumPy, as the tests read best."""

    def __init__(self, desc):
        from spacecrawl.robot.model_builder import build_model
        self.k = ArmKinematics(build_model(desc), desc)
        self.shape = (1, desc.n_arms, desc.n_joints)

    def fk(self, q):
        p, R = self.k.forward(self.k.tensor(q).reshape(self.shape))[:2]
        return p[0].numpy(), R[0].numpy()

    def solve(self, q0, pos, rot, iterations=3, weights=IKWeights(), tol=1e-7):
        q, res = self.k.solve(self.k.tensor(q0).reshape(self.shape), self.k.tensor(pos)[None], self.k.tensor(rot)[None],
                              iterations, weights, tol)
        return q.reshape(-1).numpy(), res[0].numpy()


@pytest.fixture(scope="module")
def kin(desc):
    return _Kin(desc)


def test_jacobian_matches_mujoco(desc, kin):
    """The batched geometric Jacobian equals mj_jacSite's arm columns, at a bent pose."""
    sim = BatchSim(desc)
    q = sim.joint_pos[0] + np.random.default_rng(3).uniform(-0.3, 0.3, sim.n_arm_dof)
    d = sim.get_data(0)
    d.qpos[sim.arm_qadr] = q
    mujoco.mj_forward(sim.model, d)
    _, _, J = kin.k.jacobian(kin.k.tensor(q).reshape(kin.shape))
    R = d.xmat[sim.body_id].reshape(3, 3)
    n = desc.n_joints
    for i, a in enumerate(desc.arm_names):
        jp, jr = np.zeros((3, sim.model.nv)), np.zeros((3, sim.model.nv))
        mujoco.mj_jacSite(sim.model, d, jp, jr, sim.model.site(f"{a}_ee").id)
        cols = sim.arm_vadr[i * n:(i + 1) * n]
        np.testing.assert_allclose(R @ J[0, i, :3].numpy(), jp[:, cols], atol=1e-12)
        np.testing.assert_allclose(R @ J[0, i, 3:].numpy(), jr[:, cols], atol=1e-12)


def test_fk_matches_the_simulator_in_the_body_frame(desc, kin):
    sim = BatchSim(desc)
    p, R = kin.fk(sim.joint_pos[0])
    np.testing.assert_allclose(p + sim.base_pos[0], sim.ee_pos[0], atol=1e-9)  # body at identity at reset


def test_ik_recovers_a_reachable_pose(desc, kin):
    rng = np.random.default_rng(1)
    q_nom = np.tile(np.asarray(desc.nominal_joints), desc.n_arms)
    q_true = q_nom + rng.uniform(-0.25, 0.25, q_nom.shape)
    pos, rot = kin.fk(q_true)
    q, res = kin.solve(q_nom, pos, rot, iterations=200, weights=IKWeights(posture=0.0))
    assert res.max() < 1e-6
    p2, R2 = kin.fk(q)
    np.testing.assert_allclose(p2, pos, atol=1e-6)
    np.testing.assert_allclose(R2, rot, atol=1e-5)


def test_ik_posture_keeps_the_nominal_branch_at_full_stretch(desc, kin):
    # a goal beyond the front arm's reach: the elbow must stay bent the nominal way, not flip through
    q_nom = np.tile(np.asarray(desc.nominal_joints), desc.n_arms)
    pos, rot = kin.fk(q_nom)
    pos[0, 0] += 0.45
    q = q_nom.copy()
    for _ in range(100):
        q, _ = kin.solve(q, pos, rot, iterations=3)
    assert np.sign(q[2]) == np.sign(q_nom[2]) and abs(q[2]) > 0.05


def _hold_plan(desc, T=2.0):
    p = crawl_plan(desc, T=T, dx=0.0, clearance=0.0)
    p.contact[:] = True
    return p


@pytest.mark.parametrize("cls", [DiffIKController, ImpedanceController])
def test_controllers_hold_the_nominal_stance(desc, cls):
    plan = _hold_plan(desc)
    sim = BatchSim(desc)
    sim.reset(docked=np.ones((1, desc.n_arms), bool))
    ctrl = cls()
    ctrl.reset(sim, plan)
    q0 = sim.joint_pos.copy()
    for k in range(0, len(plan.t), 2):
        cmd = ctrl.act(RobotState.from_sim(sim, plan.t[k]), plan.targets(k))
        sim.step(cmd.joint_targets, cmd.thrust, cmd.dock, cmd.joint_torque)
    np.testing.assert_allclose(cmd.joint_targets, q0, atol=2e-3)  # the nominal stance solves its own IK
    assert np.linalg.norm(sim.base_pos[0] - plan.base_pos[-1]) < 1e-3
    assert sim.docked.all()


def test_impedance_feeds_forward_the_planned_contact_force(desc):
    """tau_ff = h - J^T f on a docked arm: with the robot at rest h = 0, so it must equal -J^T f exactly."""
    plan = _hold_plan(desc)
    f = np.array([3.0, -2.0, 5.0])
    plan.ee_force[:, 1] = f
    sim = BatchSim(desc)
    sim.reset(docked=np.ones((1, desc.n_arms), bool))
    ctrl = ImpedanceController(options=ImpedanceOptions(velocity_reference=False))
    ctrl.reset(sim, plan)
    cmd = ctrl.act(RobotState.from_sim(sim, 0.0), plan.targets(0))
    d = sim.get_data(0)
    mujoco.mj_forward(sim.model, d)
    jp = np.zeros((3, sim.model.nv))
    mujoco.mj_jacSite(sim.model, d, jp, None, sim.model.site(f"{desc.arm_names[1]}_ee").id)
    n = desc.n_joints
    expected = np.zeros(desc.n_arms * n)
    expected[n:2 * n] = -jp[:, sim.arm_vadr[n:2 * n]].T @ f
    np.testing.assert_allclose(cmd.joint_torque[0], expected, atol=1e-9)


def test_dock_gate_releases_at_once_and_engages_on_arrival():
    gate = DockGate(1, 2, DockGateOptions(tolerance=0.005, timeout=0.5))

    def step(t, contact, ee, docked):
        return gate(torch.tensor([t], dtype=torch.float64), torch.tensor([contact]),
                    torch.tensor([ee], dtype=torch.float64), torch.zeros((1, 2, 3), dtype=torch.float64),
                    torch.tensor([docked]))[0].tolist()

    far, near = [0.0, 0.0, 0.03], [0.0, 0.0, 0.003]
    assert step(0.0, [True, True], [near, near], [True, True]) == [True, True]
    assert step(0.02, [False, True], [near, near], [True, True]) == [False, True]  # swing start: release
    assert step(0.5, [True, True], [far, near], [False, True]) == [False, True]  # contact start, EE not there
    assert step(0.6, [True, True], [near, near], [False, True]) == [True, True]  # arrived: dock
    assert step(0.7, [False, True], [far, near], [True, True]) == [False, True]
    assert step(0.8, [True, True], [far, near], [False, True]) == [False, True]
    assert step(1.3, [True, True], [far, near], [False, True]) == [True, True]  # timeout: dock anyway
