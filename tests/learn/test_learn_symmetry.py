"""The left-right mirror (learn/symmetry.py): the robot's mirrored motion is a motion of the
simulator, and the mirrored observation is the observation of the mirrored state."""

from __future__ import annotations

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("tensordict")

from spacecrawl.errors import SpacecrawlError  # noqa: E402
from spacecrawl.geometry import quat_to_matrix  # noqa: E402
from spacecrawl.learn.observations import ObsState, build_obs, obs_size  # noqa: E402
from spacecrawl.learn.symmetry import (M, action_mirror, augmentation, mirror_of,  # noqa: E402
                                       observation_mirror)
from spacecrawl.plan.targets import Targets  # noqa: E402
from spacecrawl.robot import load_robot  # noqa: E402
from spacecrawl.sim.engine import BatchSim  # noqa: E402


@pytest.fixture(scope="module")
def desc():
    return load_robot("reference")


def mirror_joints(q: np.ndarray, perm: np.ndarray, signs: np.ndarray) -> np.ndarray:
    """(..., zeta*nj): arm perm[i] of the result is arm i of q times the joint signs."""
    z, nj = len(perm), len(signs)
    qa = q.reshape(q.shape[:-1] + (z, nj)) * signs
    out = np.empty_like(qa)
    out[..., perm, :] = qa
    return out.reshape(q.shape)


def mirror_quat(qt: np.ndarray) -> np.ndarray:
    return qt * np.array([1.0, -1.0, 1.0, -1.0])  # R -> M R M


def test_mirror_pairs_the_arms_and_flips_the_twisting_joints(desc):
    perm, signs = mirror_of(desc)
    names = desc.arm_names
    assert [names[j] for j in perm] == ["RF", "RH", "LF", "LH"]  # LF LH RF RH
    # pan (about z), wrist_2 (z) and wrist_3 (the tool axis) turn the other way; the pitch joints do not
    np.testing.assert_array_equal(signs, [-1, 1, 1, 1, -1, -1])
    p3, _ = mirror_of(load_robot("three_arm"))
    assert sorted(p3.tolist()) == [0, 1, 2]


def test_an_asymmetric_robot_is_refused(desc):
    from dataclasses import replace

    m = list(desc.mounts)
    m[0] = replace(m[0], position=(m[0].position[0] + 0.05, *m[0].position[1:]))
    with pytest.raises(SpacecrawlError, match="mirror"):
        mirror_of(replace(desc, mounts=tuple(m)))


@pytest.mark.parametrize("lift, tol, joint_tol", [(0.1, 1e-9, 1e-9), (0.0, 5e-3, 2e-2)])
def test_mirrored_motion_is_a_motion_of_the_simulator(desc, lift, tol, joint_tol):
    """Start env 1 at the mirror image of env 0, drive both with mirrored commands (one arm docked):
    env 1 stays the mirror image of env 0. This is what makes reusing a transition's advantage for
    its mirror image valid. Away from the surface the mirror is exact. With the pads on it, it is
    not: 2.3 mm of body position and 8 mrad of joint angle after 0.8 s here (pads pressed on the
    surface by the random joint targets), with or without friction and at any solver
    tolerance, so it comes from where the collision code puts the contact points, not from the
    solver; that is a tenth of the observation noise of Appendix A.3 (2.5 cm)."""
    perm, signs = mirror_of(desc)
    sim = BatchSim(desc, n_envs=2)
    rng = np.random.default_rng(3)
    q0 = sim.q_nominal.copy()
    q0[0:3] += [0.03, 0.05, lift]
    q0[3:7] = [np.cos(0.05), 0.02, -0.03, np.sin(0.05)]
    q0[3:7] /= np.linalg.norm(q0[3:7])
    q0[sim.arm_qadr] += rng.uniform(-0.1, 0.1, sim.n_arm_dof)
    q1 = q0.copy()
    q1[0:3] *= M
    q1[3:7] = mirror_quat(q0[3:7])
    q1[sim.arm_qadr] = mirror_joints(q0[sim.arm_qadr], perm, signs)
    v0 = np.zeros(sim.model.nv)
    v0[0:3], v0[3:6] = [0.01, -0.02, 0.005], [0.01, 0.02, -0.03]
    v0[sim.arm_vadr] = rng.uniform(-0.2, 0.2, sim.n_arm_dof)
    v1 = v0.copy()
    v1[0:3] *= M
    v1[3:6] = -M * v0[3:6]  # body-frame angular velocity: a pseudovector
    v1[sim.arm_vadr] = mirror_joints(v0[sim.arm_vadr], perm, signs)
    dock0 = np.array([True, False, False, False])
    dock1 = np.empty_like(dock0)
    dock1[perm] = dock0
    sim.reset(qpos=np.stack([q0, q1]), qvel=np.stack([v0, v1]), docked=np.stack([dock0, dock1]))
    start = sim.base_pos[0]
    u = sim.joint_pos[0].copy()
    for _ in range(40):
        u = u + rng.uniform(-0.02, 0.02, u.shape)
        thrust = rng.uniform(-5, 5, 3)
        sim.step(np.stack([u, mirror_joints(u, perm, signs)]), np.stack([thrust, thrust * M]))
    assert np.linalg.norm(sim.base_pos[0] - start) > 0.005  # it moved
    assert sim.docked[0, 0] and sim.docked[1, perm[0]]
    np.testing.assert_allclose(sim.base_pos[1], sim.base_pos[0] * M, atol=tol)
    np.testing.assert_allclose(sim.base_quat[1], mirror_quat(sim.base_quat[0]), atol=tol)
    np.testing.assert_allclose(sim.joint_pos[1], mirror_joints(sim.joint_pos[0], perm, signs), atol=joint_tol)
    np.testing.assert_allclose(sim.ee_pos[1][perm], sim.ee_pos[0] * M, atol=tol)


def test_mirrored_observation_is_the_observation_of_the_mirrored_state(desc):
    perm, signs = mirror_of(desc)
    rng = np.random.default_rng(0)
    z, nd = desc.n_arms, desc.n_arms * desc.n_joints
    sim = BatchSim(desc, n_envs=2)
    q0 = sim.q_nominal.copy()
    q0[3:7] = [np.cos(0.1), 0.03, 0.02, np.sin(0.1)]
    q0[3:7] /= np.linalg.norm(q0[3:7])
    q0[0:3] += [0.02, 0.04, 0.01]
    q0[sim.arm_qadr] += rng.uniform(-0.1, 0.1, nd)
    q1 = q0.copy()
    q1[0:3] *= M
    q1[3:7] = mirror_quat(q0[3:7])
    q1[sim.arm_qadr] = mirror_joints(q0[sim.arm_qadr], perm, signs)
    sim.reset(qpos=np.stack([q0, q1]))

    def state(e: int, v, w, qd, docked) -> ObsState:
        return ObsState(sim.base_pos[e:e + 1], sim.base_rotation[e:e + 1], v[None], w[None], sim.joint_pos[e:e + 1],
                        qd[None], sim.ee_pos[e:e + 1], quat_to_matrix(sim.ee_quat[e:e + 1])[..., :, 2], docked[None])

    def target(bp, R, bv, ee, contact, thrust) -> Targets:
        return Targets(base_pos=bp[None], base_rot=R[None], base_vel=bv[None], ee_pos=ee[None], contact=contact[None],
                       thrust_body=thrust[None])

    v, w, qd = rng.normal(size=3), rng.normal(size=3), rng.normal(size=nd)
    docked = np.array([True, False, True, False])
    tgts = [(rng.normal(size=3) * 0.1, quat_to_matrix(np.array([0.99, 0.05, -0.08, 0.1]) / np.linalg.norm(
        [0.99, 0.05, -0.08, 0.1])), rng.normal(size=3), rng.normal(size=(z, 3)), rng.uniform(size=z) < 0.5,
        rng.normal(size=3)) for _ in range(3)]
    q_ref, prev_a, thrust_ff = rng.normal(size=nd), rng.normal(size=nd + 3), rng.normal(size=3)

    def mirror_target(t):
        bp, R, bv, ee, c, th = t
        ee_m, c_m = np.empty_like(ee), np.empty_like(c)
        ee_m[perm], c_m[perm] = ee * M, c
        return bp * M, (R * M[:, None]) * M[None], bv * M, ee_m, c_m, th * M

    from spacecrawl.surface import Surface

    surface = sim.surface if sim.surface is not None else Surface()
    dock_m = np.empty_like(docked)
    dock_m[perm] = docked
    a_idx, a_sign = action_mirror(desc)
    obs0 = build_obs(state(0, v, w, qd, docked), target(*tgts[0]), [target(*t) for t in tgts[1:]], q_ref[None],
                     sim.q_nominal[sim.arm_qadr], prev_a[None], surface, thrust_ff[None])
    obs1 = build_obs(state(1, v * M, -M * w, mirror_joints(qd, perm, signs), dock_m), target(*mirror_target(tgts[0])),
                     [target(*mirror_target(t)) for t in tgts[1:]], mirror_joints(q_ref, perm, signs)[None],
                     sim.q_nominal[sim.arm_qadr], (prev_a[a_idx] * a_sign)[None], surface, (thrust_ff * M)[None])
    assert obs0.shape[1] == obs_size(z, nd, 2)
    idx, sign = observation_mirror(desc, 2)
    assert np.abs(obs1 - obs0).max() > 0.1  # the mirror is not the identity here
    np.testing.assert_allclose(obs0[:, idx] * sign, obs1, atol=1e-5)


def test_augmentation_appends_the_mirror_and_is_an_involution(desc):
    from tensordict import TensorDict

    n_obs = obs_size(desc.n_arms, desc.n_arms * desc.n_joints, 2)
    f = augmentation(desc, 2)
    obs = TensorDict({"policy": torch.randn(5, n_obs), "critic": torch.randn(5, n_obs + 1 + desc.n_arms)},
                     batch_size=[5])
    act = torch.randn(5, desc.action_size)
    o2, a2 = f(obs=obs, actions=act)
    assert o2.batch_size[0] == 10 and a2.shape == (10, desc.action_size)
    torch.testing.assert_close(o2["policy"][:5], obs["policy"])
    o4, a4 = f(obs=o2[5:], actions=a2[5:])
    torch.testing.assert_close(o4["policy"][5:], obs["policy"])
    torch.testing.assert_close(o4["critic"][5:], obs["critic"])
    torch.testing.assert_close(a4[5:], act)
    # thrust: y flips, x and z stay
    torch.testing.assert_close(a2[5:, -3:], act[:, -3:] * torch.tensor([1.0, -1.0, 1.0]))
