"""The residual's optional body action (learn/residual.py `body_map`): a body offset becomes joint
offsets of the docked arms that keep their EEs where they are in the world, the simulated body
moves the way the action says, and training and deployment agree on the action's size."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("rsl_rl")

from synthetic_plans import crawl_plan  # noqa: E402

from spacecrawl.config import ConfigError  # noqa: E402
from spacecrawl.geometry import quat_to_matrix  # noqa: E402
from spacecrawl.learn.config import load_train_config  # noqa: E402
from spacecrawl.learn.controller import make_policy_controller  # noqa: E402
from spacecrawl.learn.env import TrackingEnv  # noqa: E402
from spacecrawl.learn.observations import obs_size  # noqa: E402
from spacecrawl.learn.policy_file import save_constant_policy  # noqa: E402
from spacecrawl.learn.residual import body_map  # noqa: E402
from spacecrawl.robot import load_robot  # noqa: E402
from spacecrawl.robot.kinematics import ArmKinematics  # noqa: E402
from spacecrawl.robot.model_builder import build_model  # noqa: E402
from spacecrawl.evaluate.controllers import make_controller  # noqa: E402
from spacecrawl.evaluate.runner import run_tracking  # noqa: E402

N = 4


@pytest.fixture(scope="module")
def desc():
    return load_robot("reference")


def _rotvec(R: np.ndarray) -> np.ndarray:
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]) / 2
    return v  # small rotations: sin(angle) axis = angle axis


def test_body_map_keeps_docked_effectors_still_in_the_world(desc):
    """Joints moved by body_map @ (dp, dtheta) put every docked EE where the old EE pose is seen
    from the moved body (first order); free arms do not move."""
    kin = ArmKinematics(build_model(desc), desc)
    rng = np.random.default_rng(0)
    q = np.tile(np.asarray(desc.nominal_joints, float), desc.n_arms)[None] + rng.uniform(-0.2, 0.2, (2, 24))
    docked = np.array([[True, True, True, False], [True, False, True, True]])
    M = body_map(kin, q, docked).numpy()
    assert M.shape == (2, 24, 6)
    delta = np.array([[2e-3, -1e-3, 1.5e-3, 3e-3, -2e-3, 1e-3], [-1e-3, 2e-3, 0.0, -2e-3, 0.0, 4e-3]])
    q_new = q + (M @ delta[..., None])[..., 0]
    x0, R0, _ = (t.numpy() for t in kin.jacobian(torch.as_tensor(q).reshape(2, 4, 6)))
    x1, R1, _ = (t.numpy() for t in kin.jacobian(torch.as_tensor(q_new).reshape(2, 4, 6)))
    for b in range(2):
        dp, dth = delta[b, :3], delta[b, 3:]
        for i in range(4):
            if not docked[b, i]:
                np.testing.assert_array_equal(q_new[b, 6 * i:6 * i + 6], q[b, 6 * i:6 * i + 6])
                continue
            want = x0[b, i] - dp - np.cross(dth, x0[b, i])
            moved = np.linalg.norm(want - x0[b, i])
            assert np.linalg.norm(x1[b, i] - want) < 0.05 * moved
            turn = _rotvec(R1[b, i] @ R0[b, i].T)  # the EE turns against the body: -dtheta
            assert np.linalg.norm(turn + dth) < 0.05 * np.linalg.norm(dth)


@pytest.fixture(scope="module")
def plans(desc):
    return [crawl_plan(desc, T=4.0, dx=0.05).subsampled(desc.policy_hz)]


@pytest.fixture(scope="module")
def env(plans) -> TrackingEnv:
    cfg = replace(load_train_config("cpu").env, randomize_share=0.0, body_action_scale=(0.005, 0.01))
    return TrackingEnv(cfg, N, plans, n_threads=1, seed=0)


def test_body_action_widens_the_action_and_observation(env: TrackingEnv, desc):
    assert env.num_actions == desc.action_size + 6
    want = obs_size(env.zeta, env.n_dof, len(env.cfg.preview_s), 6)
    assert env.obs_size == want and env.get_observations()["policy"].shape == (N, want)


@pytest.mark.slow
def test_a_body_action_moves_the_docked_body_by_its_offset(env: TrackingEnv):
    """From the same start, a held body action of +1 cm along the body x axis (and +2 cm along y in
    a second env) moves the body that way relative to a zero action. The docked body swings about
    the new pose at about 0.6 Hz (the servos' stiffness against its mass), so the offset is averaged
    over 2 s, which also see swings and touch-downs."""
    _start_all_at_the_plan_start(env)
    a = torch.zeros(N, env.num_actions)
    body = env.n_dof + 3
    a[1, body + 0] = 2.0  # 2 units x 5 mm: +1 cm along the body x axis
    a[2, body + 1] = 4.0  # +2 cm along y
    moved = []
    for _ in range(100):
        env.step(a)
        R = quat_to_matrix(env.sim.base_quat[0])
        moved.append((env.sim.base_pos - env.sim.base_pos[0]) @ R)  # body frame, relative to the zero action
    moved = np.mean(moved, axis=0)
    np.testing.assert_allclose(moved[1], [0.01, 0.0, 0.0], atol=4e-3)
    np.testing.assert_allclose(moved[2], [0.0, 0.02, 0.0], atol=8e-3)
    np.testing.assert_allclose(moved[3], 0.0, atol=1e-9)  # env 3 is a second zero action

def _start_all_at_the_plan_start(env: TrackingEnv) -> None:
    """Every env at plan 0's first sample, from its clean (docked) start."""
    ids = np.arange(env.n)
    env._reset_envs(ids)
    env.plan_id[:] = 0
    env.k0[:] = 0
    env.k[:] = 0
    env.k_end[:] = env.max_episode_length
    env.sim.reset(torch.as_tensor(ids), qpos=np.tile(env._clean["qpos"][0, 0], (env.n, 1)),
                  docked=np.tile(env._clean["docked"][0, 0], (env.n, 1)))
    env.ctrl.reset_envs(ids, env.sim.tensors().joint_pos.cpu().numpy())
    env._obs = env._observe()


def _export(tmp_path, desc, action: torch.Tensor, body_scale) -> None:
    body = 6 if any(body_scale) else 0
    save_constant_policy(tmp_path / "policy.pt", action[0], obs_size(desc.n_arms, desc.n_arms * desc.n_joints, 2, body))
    meta = {"obs_size": obs_size(desc.n_arms, desc.n_arms * desc.n_joints, 2, body),
            "action_size": desc.action_size + body, "robot": desc.name, "joint_action_scale": 0.03,
            "thrust_action_scale": 4.0, "body_action_scale": list(body_scale), "preview_s": [0.2, 0.5],
            "action_clip": 5.0, "policy_hz": desc.policy_hz, "base_controller": "impedance"}
    (tmp_path / "policy.json").write_text(json.dumps(meta))


@pytest.mark.slow
def test_deployed_body_action_policy(tmp_path, desc):
    """A deployed policy with a body action: zeros track exactly like its base; a constant body
    offset of 5 mm shifts the tracked body by about that much (on average: it swings about it)."""
    plan = crawl_plan(desc, T=4.0, dx=0.0)
    _export(tmp_path, desc, torch.zeros(1, desc.action_size + 6), (0.005, 0.01))
    zero = run_tracking(plan, make_policy_controller(tmp_path))
    base = run_tracking(plan, make_controller("rl-base", policy=tmp_path))
    assert zero.summary["mean_error_m"] == base.summary["mean_error_m"]
    a = torch.zeros(1, desc.action_size + 6)
    a[0, desc.action_size + 2] = 1.0  # +5 mm along the body z axis: away from the surface
    shifted_dir = tmp_path / "shifted"
    shifted_dir.mkdir()
    _export(shifted_dir, desc, a, (0.005, 0.01))
    shifted = run_tracking(plan, make_policy_controller(shifted_dir))
    dz = shifted.series["achieved_base_pos"][:, 2] - zero.series["achieved_base_pos"][:, 2]
    # after the base's 1 s dock blend (during it the docked arms partly follow the measured body,
    # which amplifies any body offset), averaged over the body's swing about its new pose
    settled = dz[int(1.5 * desc.policy_hz):].mean()
    assert 0.0035 < settled < 0.008, settled


def test_body_action_config_is_checked(tmp_path):
    text = (load_train_config.__globals__["resolve_config"]("cpu", "training")).read_text()
    bad = tmp_path / "bad.toml"
    line = next(ln for ln in text.splitlines() if ln.startswith("body_action_scale = "))
    bad.write_text(text.replace(line, "body_action_scale = [-1.0, 0.0]"))
    with pytest.raises(ConfigError, match="body_action_scale"):
        load_train_config(bad)
    short = tmp_path / "short.toml"
    short.write_text(text.replace(line, "body_action_scale = [0.01]"))
    with pytest.raises(ConfigError, match="body_action_scale"):
        load_train_config(short)
