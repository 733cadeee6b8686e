"""The MuJoCo Warp backend (sim/warp_batch.py) against the C backend on the warp CPU device: the
same commands give the same motion (within float32), the same dock events, and the same momentum
conservation free-floating. Two worlds, 1 s simulated (about 30 s here, most of it the kernels'
first compilation, cached afterwards in ~/.cache/warp)."""

from __future__ import annotations

import os

import numpy as np
import pytest

pytest.importorskip("mujoco_warp")

from spacecrawl.sim.engine import BatchSim  # noqa: E402

pytestmark = pytest.mark.slow  # Warp kernels compile on first use (~20 s)

N, STEPS = 2, 50  # worlds; policy steps (1 s at 50 Hz)
# Warp's device for these tests: its CPU device in CI; a GPU check sets cuda:0 (benchmarks/gpu/check.sh)
WARP_DEVICE = os.environ.get("SPACECRAWL_WARP_DEVICE", "cpu")
BODY_TOL_M, JOINT_TOL_RAD = 1e-3, 1e-2  # the bounds (measured: about 1e-4 m and 1e-3 rad)


def _swing(q0, k, dt, amplitude=0.15):
    return q0 + amplitude * np.sin(2 * np.pi * 0.5 * k * dt + np.arange(q0.shape[1]))


def _run(robot, backend: str, hover: float | None = None, offset: float = 0.0):
    """Arms swinging. hover: start that high above the docking height, undocked, dock all arms at
    step 5 and release RF at step 30; None: start docked, release LF at step 10."""
    sim = BatchSim(robot, n_envs=N, n_threads=1, backend=backend, device=WARP_DEVICE if backend == "warp" else "cpu")
    q = np.tile(sim.q_nominal, (N, 1))
    if hover is None:
        sim.reset(qpos=q, docked=np.ones((N, robot.n_arms), bool))
    else:
        q[:, 2] += hover
        sim.reset(qpos=q)
    q0 = sim.joint_pos.copy()
    q0[:, 0] += offset
    dock = np.ones((N, robot.n_arms), bool) if hover is None else np.zeros((N, robot.n_arms), bool)
    events, com = [], []
    for k in range(STEPS):
        if hover is None and k == 10:
            dock[:, 0] = False
        if hover is not None and k == 5:
            dock[:] = True
        if hover is not None and k == 30:
            dock[:, robot.arm_names.index("RF")] = False
        amplitude = 0.15 if hover is None or hover >= 1.0 else 0.02  # near the surface: keep the pads in reach
        ev = sim.step(_swing(q0, k, sim.dt, amplitude), np.zeros((N, 3)),
                      dock if hover is None or hover < 1.0 else None)
        events.append(np.stack([ev.dock_engaged, ev.dock_released, ev.dock_broken]))
        com.append(sim.com.copy())
    return sim, np.array(events), np.array(com)


@pytest.fixture(scope="module")
def docked_runs(robot):
    return {b: _run(robot, b) for b in ("mujoco", "warp")}


def test_same_motion_with_a_dock_releasing(docked_runs):
    (a, ev_a, _), (b, ev_b, _) = docked_runs["mujoco"], docked_runs["warp"]
    assert np.abs(a.base_pos - b.base_pos).max() < BODY_TOL_M
    assert np.abs(a.joint_pos - b.joint_pos).max() < JOINT_TOL_RAD
    assert np.array_equal(ev_a, ev_b) and ev_a[:, 1].any()  # the same release, at the same step
    assert np.array_equal(a.docked, b.docked)


def test_same_dock_engagement_and_release(robot):
    runs = {bk: _run(robot, bk, hover=0.5 * robot.capture_distance) for bk in ("mujoco", "warp")}
    (a, ev_a, _), (b, ev_b, _) = runs["mujoco"], runs["warp"]
    assert ev_a[:, 0].any() and ev_a[:, 1].any()  # docks engaged, then one released
    assert np.array_equal(ev_a, ev_b)
    assert np.abs(a.base_pos - b.base_pos).max() < BODY_TOL_M


def test_same_momentum_conservation_free_floating(robot):
    drift = {}
    for bk in ("mujoco", "warp"):
        sim, _, com = _run(robot, bk, hover=1.5)
        drift[bk] = np.abs(com - com[0]).max()
    assert drift["mujoco"] < 1e-6  # arm motion cannot move the centre of mass
    assert drift["warp"] < 1e-4  # float32


def test_two_iterations_train_on_warp_checkpoint_and_resume(tmp_path):
    """`train --config paper --backend warp --device cpu`: the paper's formulation, the path that
    stays on the device (simulation, targets, observations, rewards, PPO), on Warp's CPU device."""
    pytest.importorskip("rsl_rl")
    import json
    from dataclasses import replace

    import torch

    from spacecrawl.learn.config import load_train_config
    from spacecrawl.learn.train import train
    from test_learn_train import synthetic_plans

    def warp(iterations):
        cfg = load_train_config("paper")
        assert not cfg.env.residual and cfg.env.targets == "plans"
        return replace(cfg, envs=4, steps_per_env=8, iterations=iterations, save_interval=1,
                       policy=replace(cfg.policy, actor_hidden=(32,), critic_hidden=(32,)),
                       ppo=replace(cfg.ppo, epochs=1, mini_batches=2), sim=replace(cfg.sim, backend="warp", device=WARP_DEVICE))

    out, plans = tmp_path / "run", synthetic_plans()
    m = train(warp(2), out, log=lambda s: None, plans=plans)
    assert m["iteration"] == 1 and m["samples"] == 2 * 4 * 8
    m = train(warp(3), out, resume=True, log=lambda s: None, plans=plans)
    assert m["iteration"] == 2
    assert torch.load(out / "checkpoints" / "latest.pt", weights_only=True)["iteration"] == 2
    rows = [json.loads(s) for s in (out / "metrics.jsonl").read_text().splitlines()]
    assert [r["iteration"] for r in rows] == [0, 1, 2] and all(np.isfinite(r["track/body_err"]) for r in rows)


@pytest.mark.parametrize("backend", ["mujoco", "warp"])
def test_sensors_are_current_after_a_step(robot, backend):
    """After a policy step the EE sensors describe the new state, on both backends (MJWarp's step,
    like mj_step, leaves them from before its last substep: 1.4 mm behind a swinging arm)."""
    import mujoco

    sim = BatchSim(robot, n_envs=1, n_threads=1, backend=backend, device=WARP_DEVICE if backend == "warp" else "cpu")
    q = np.tile(sim.q_nominal, (1, 1))
    q[:, 2] += 0.5
    sim.reset(qpos=q)
    q0 = sim.joint_pos
    for k in range(5):
        sim.step(q0 + 0.3 * np.sin(k), np.zeros((1, 3)))
    d = mujoco.MjData(sim.model)
    d.qpos[:], d.qvel[:] = sim.qpos[0], sim.qvel[0]
    mujoco.mj_forward(sim.model, d)
    assert np.abs(d.sensordata[sim._s_ee_pos] - sim.ee_pos[0]).max() < 1e-5  # float32 on warp


def test_unknown_warp_device_is_a_one_line_error_before_any_work(tmp_path, capsys):
    from spacecrawl.cli import main

    out = tmp_path / "run"
    rc = main(["train", "--config", "paper", "--backend", "warp", "--device", "cuda:99", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc != 0 and "no device 'cuda:99'" in err and "Traceback" not in err
    assert not out.exists()  # nothing was started: no library solved, no run folder
