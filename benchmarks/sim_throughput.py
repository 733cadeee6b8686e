"""Throughput of the batched simulator as a training engine.

env_steps_per_s: policy steps (20 ms simulated each) per second over N robots on 2 threads,
including what a controller needs each step: writing joint targets, thrust and dock commands,
and reading base state, joints, EE poses, dock forces and events.
raw_steps_per_s: bare mujoco.batch stepping of the same model over the same simulated time
(same N, same substeps), at its best thread count, measured in the same run (the C backend, also
when --backend warp measures env_steps_per_s on MuJoCo Warp on --device).
With --backend warp the step is the training path's: commands already on the device, the state read
back as device tensors (`BatchSim.step_tensors`, `tensors()`), nothing copied to the host; and
raw_warp_steps_per_s is bare MJWarp stepping of the same worlds (controls written, nothing read).
Prints one JSON line; medians over repeats.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np
import torch

from spacecrawl.robot import load_robot
from spacecrawl.sim.engine import BatchSim
from spacecrawl.sim.thrusters import split_thrust


def commands(sim: BatchSim, steps: int):
    """The same command sequence for both measurements: arms swaying, random thrust, docks held."""
    rng = np.random.default_rng(0)
    q0 = sim.q_nominal[sim.arm_qadr]
    for k in range(steps):
        yield q0 + 0.05 * np.sin(0.1 * k), rng.uniform(-5, 5, (sim.n, 3))


def _sync(sim: BatchSim) -> None:
    if sim.device.type == "cuda":
        torch.cuda.synchronize(sim.device)


def env_rate(sim: BatchSim, steps: int) -> float:
    dock = np.ones((sim.n, sim.zeta), bool)
    cmds = list(commands(sim, steps))
    if sim.backend == "warp":  # the device-resident path training runs
        T = lambda x: torch.as_tensor(np.broadcast_to(x, (sim.n, np.shape(x)[-1])).copy(), dtype=sim.dtype,  # noqa: E731
                                      device=sim.device)
        cmds = [(T(q), T(th)) for q, th in cmds]
        dock_t = torch.as_tensor(dock, device=sim.device)
        _sync(sim)
        t0 = time.perf_counter()
        for targets, thrust in cmds:
            sim.step_tensors(targets, thrust, dock_t)
            _ = sim.tensors()  # what the environment reads each step
        _sync(sim)
        return sim.n * steps / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    for targets, thrust in cmds:
        sim.step(targets, thrust, dock)
        # what a controller / reward reads each step
        _ = (sim.base_pos, sim.base_quat, sim.base_lin_vel, sim.base_ang_vel, sim.joint_pos, sim.joint_vel,
             sim.ee_pos, sim.ee_quat, sim.dock_force, sim.events.body_collision)
    return sim.n * steps / (time.perf_counter() - t0)


def raw_rate(sim: BatchSim, steps: int) -> float:
    """Bare stepping of either backend: controls written straight into the state rows (on its
    device), nothing read back."""
    ctrl = sim.field("ctrl")
    cmds = [torch.as_tensor(np.hstack([np.broadcast_to(q, (sim.n, q.size)), split_thrust(th, sim.thrust_max)]),
                            dtype=ctrl.dtype, device=ctrl.device) for q, th in commands(sim, steps)]
    _sync(sim)
    t0 = time.perf_counter()
    for c in cmds:
        ctrl.copy_(c)
        sim.batch.step(nstep=sim.substeps)
    _sync(sim)
    return sim.n * steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=256)
    ap.add_argument("--steps", type=int, default=25)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    ap.add_argument("--backend", default="mujoco", choices=("mujoco", "warp"))
    ap.add_argument("--device", default="cpu", help="Warp device for --backend warp (cpu, cuda:0)")
    ap.add_argument("--raw-steps", type=int, help="policy steps per C-backend reference measurement (default: --steps)")
    ap.add_argument("--raw-threads", help="thread counts of the C-backend reference, comma-separated "
                                          "(default: 1, 2 and the machine's cores)")
    args = ap.parse_args()
    raw_steps = args.raw_steps or args.steps
    desc = load_robot()
    sim = BatchSim(desc, n_envs=args.envs, n_threads=2, backend=args.backend, device=args.device)
    sim.reset(docked=np.ones((args.envs, desc.n_arms), bool))
    refs = {}
    threads = ([int(t) for t in args.raw_threads.split(",")] if args.raw_threads
               else sorted({1, 2, os.cpu_count() or 2}))
    for nthread in threads:
        refs[nthread] = BatchSim(desc, n_envs=args.envs, n_threads=nthread)
        refs[nthread].reset(docked=np.ones((args.envs, desc.n_arms), bool))
        raw_rate(refs[nthread], 2)
    env_rate(sim, 2)
    warp = args.backend == "warp"
    if warp:
        raw_rate(sim, 2)
    # interleave the measurements so machine noise hits both sides alike; ratio of medians
    envs, raws, raw_warps = [], {k: [] for k in refs}, []
    for _ in range(args.repeats):
        for k, ref in refs.items():
            raws[k].append(raw_rate(ref, raw_steps))
        envs.append(env_rate(sim, args.steps))
        if warp:
            raw_warps.append(raw_rate(sim, args.steps))
    env = float(np.median(envs))
    best_thread = max(raws, key=lambda k: np.median(raws[k]))
    raw = float(np.median(raws[best_thread]))
    out = {"benchmark": "sim_throughput", "backend": args.backend, "device": args.device, "envs": args.envs,
           "threads": 2, "sim_seconds_per_step": sim.dt,
           "substeps": sim.substeps, "env_steps_per_s": round(env, 1), "raw_steps_per_s": round(raw, 1),
           "raw_best_threads": best_thread, "ratio": round(env / raw, 3),
           "realtime_factor": round(env * sim.dt, 1)}
    if warp:
        out["raw_warp_steps_per_s"] = round(float(np.median(raw_warps)), 1)
        out["ratio_vs_raw_warp"] = round(env / out["raw_warp_steps_per_s"], 3)
    print(json.dumps(out))


if __name__ == "__main__":
    main()
