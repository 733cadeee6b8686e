"""Synthetic plans for the tracking tests (built in code, so the tests do not need the planner)."""

from __future__ import annotations

import numpy as np

from spacecrawl.geometry import matrix_to_euler, quat_to_matrix
from spacecrawl.plan.track import TrackPlan
from spacecrawl.robot.centroidal import centroidal_model
from spacecrawl.surface import FlatSurface


def min_jerk(t: np.ndarray, t0: float, t1: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity, acceleration of a 0 -> 1 quintic between t0 and t1 (flat outside)."""
    d = max(t1 - t0, 1e-9)
    s = np.clip((t - t0) / d, 0.0, 1.0)
    inside = (t > t0) & (t < t1)
    p = 10 * s**3 - 15 * s**4 + 6 * s**5
    v = np.where(inside, (30 * s**2 - 60 * s**3 + 30 * s**4) / d, 0.0)
    a = np.where(inside, (60 * s - 180 * s**2 + 120 * s**3) / d**2, 0.0)
    return p, v, a


def crawl_plan(desc, T: float = 6.0, dx: float = 0.2, hz: float = 100.0, clearance: float = 0.05,
               swing: float = 0.8) -> TrackPlan:
    """A crawl gait: the body moves dx along x while each arm in turn swings dx forward (one at a time)."""
    cm = centroidal_model(desc)
    t = np.arange(int(round(T * hz)) + 1) / hz
    K, zeta = len(t), desc.n_arms
    p, v, a = min_jerk(t, 0.5, T - 0.5)
    base = np.zeros((K, 3))
    base[:, 2] = desc.initial_height
    base[:, 0] = dx * p
    vel = np.zeros((K, 3))
    vel[:, 0] = dx * v
    acc = np.zeros((K, 3))
    acc[:, 0] = dx * a
    ee0 = cm.nominal_ee + np.array([0.0, 0.0, desc.initial_height])  # world, body at (0, 0, h0)
    ee = np.repeat(ee0[None], K, axis=0)
    contact = np.ones((K, zeta), bool)
    swing = min(swing, (T - 1.6) / zeta)  # short plans: shorter swings, so that all of them fit
    gap = (T - 1.6 - zeta * swing) / max(zeta - 1, 1)
    # hind arms first: a front arm swinging forward before the body has moved would stretch out
    order = sorted(range(zeta), key=lambda i: (desc.mounts[i].position[0], i))
    for slot, j in enumerate(order):
        s0 = 0.8 + slot * (swing + gap)
        s1 = s0 + swing
        sp, _, _ = min_jerk(t, s0, s1)
        ee[:, j, 0] = ee0[j, 0] + dx * sp
        lift = np.where((t > s0) & (t < s1), np.sin(np.pi * (t - s0) / swing) ** 2, 0.0)
        ee[:, j, 2] = ee0[j, 2] + clearance * lift
        contact[:, j] = ~((t >= s0) & (t < s1))
    return TrackPlan(t=t, base_pos=base, base_euler=np.zeros((K, 3)), base_vel=vel, base_omega=np.zeros((K, 3)),
                     thrust_body=cm.mass * acc, ee_pos=ee, ee_force=np.zeros((K, zeta, 3)), contact=contact,
                     arm_names=desc.arm_names, robot=desc, surface=FlatSurface(), name="synthetic-crawl",
                     base_acc=acc)


def recorded_plan(result, plan: TrackPlan) -> TrackPlan:
    """A plan that a run tracked perfectly: the run's own 50 Hz states, upsampled to the plan's 100 Hz.

    Odd 100 Hz samples are midpoints (linear); the harness plays every second sample, i.e. exactly
    the recorded ones. The contact flags are the dock commands the run sent.
    """
    s = result.series
    t50 = s["t"]
    K = len(t50)
    t = np.linspace(t50[0], t50[-1], 2 * K - 1)

    def up(a):
        a = np.asarray(a, float)
        out = np.empty((2 * K - 1,) + a.shape[1:])
        out[0::2] = a
        out[1::2] = 0.5 * (a[:-1] + a[1:])
        return out

    dock = np.vstack([s["cmd_dock"], s["cmd_dock"][-1:]])  # command at t_k (last one repeated)
    contact = np.repeat(dock, 2, axis=0)[: 2 * K - 1]
    euler = matrix_to_euler(quat_to_matrix(s["achieved_base_quat"]))
    pos = s["achieved_base_pos"]
    vel = np.gradient(pos, t50, axis=0)
    zeta = plan.robot.n_arms
    return TrackPlan(t=t, base_pos=up(pos), base_euler=up(euler), base_vel=up(vel),
                     base_omega=np.zeros((2 * K - 1, 3)), thrust_body=up(np.vstack([s["cmd_thrust"],
                                                                                      s["cmd_thrust"][-1:]])),
                     ee_pos=up(s["achieved_ee_pos"]), ee_force=np.zeros((2 * K - 1, zeta, 3)), contact=contact,
                     arm_names=plan.arm_names, robot=plan.robot, surface=plan.surface, name="recorded")
