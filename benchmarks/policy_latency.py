"""Inference latency of an exported policy on one thread: the network alone (TorchScript, one
observation) and the whole controller step (IK reference, observation, network, action map) of
learn/controller.py for one robot (for the shipped residual policy: the impedance baseline it
corrects, the observation, the network and the action map). Median and 95th percentile in microseconds. Prints one JSON line.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from spacecrawl.control.interface import RobotState
from spacecrawl.learn.controller import default_policy_path, make_policy_controller
from spacecrawl.plan.track import TrackPlan
from spacecrawl.robot import load_robot
from spacecrawl.sim.engine import BatchSim


def _stats(ts: list[float]) -> tuple[float, float]:
    a = np.array(ts) * 1e6
    return round(float(np.median(a)), 1), round(float(np.percentile(a, 95)), 1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policy", help="policy.pt, or a directory holding it (default: the shipped policy)")
    ap.add_argument("--repeats", type=int, default=2000)
    ap.add_argument("--json", action="store_true", help="print only the JSON line")
    args = ap.parse_args()
    torch.set_num_threads(1)
    path = args.policy or default_policy_path()
    ctl = make_policy_controller(path)
    desc = load_robot("reference")
    sim = BatchSim(desc, n_envs=1, n_threads=1)
    sim.reset(docked=np.ones((1, desc.n_arms), bool))
    K = 501  # a 10 s plan at 50 Hz that holds the start pose
    ee = sim.ee_pos[0]
    z = np.zeros((K, 3))
    plan = TrackPlan(t=np.arange(K) / desc.policy_hz, base_pos=np.tile(sim.base_pos[0], (K, 1)), base_euler=z,
                     base_vel=z, base_omega=z, thrust_body=z, ee_pos=np.tile(ee, (K, 1, 1)),
                     ee_force=np.zeros((K, desc.n_arms, 3)), contact=np.ones((K, desc.n_arms), bool),
                     arm_names=desc.arm_names, robot=desc, surface=sim.surface, name="hold")
    ctl.reset(sim, plan)
    obs = torch.zeros(1, ctl.meta["obs_size"])
    net, act = [], []
    with torch.inference_mode():
        for _ in range(200):
            ctl.net(obs)
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            ctl.net(obs)
            net.append(time.perf_counter() - t0)
    state = RobotState.from_sim(sim, 0.0)
    tg = plan.targets(0)
    for k in range(min(args.repeats, 500)):
        t0 = time.perf_counter()
        ctl.act(state, tg)
        act.append(time.perf_counter() - t0)
    n_med, n_p95 = _stats(net)
    a_med, a_p95 = _stats(act)
    out = {"benchmark": "policy_latency", "policy": str(path), "threads": 1, "obs_size": ctl.meta["obs_size"],
           "network_us_median": n_med, "network_us_p95": n_p95, "controller_step_us_median": a_med,
           "controller_step_us_p95": a_p95}
    if not args.json:
        print(f"network {n_med} us median (p95 {n_p95}); whole controller step {a_med} us median")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
