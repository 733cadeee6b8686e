"""Synthetic crawl targets as a plan library: the training environment's second target source.

`plan_library.py` solves planner trajectories; this module writes the closed-form crawls of
`targets.CrawlTargets` (minimum-jerk body glide, one arm swinging at a time, optional free
approach) into the same `TrackPlan` arrays, sampled at the robot's control rate. The one training
environment (learn/env.py) then tracks either source the same way: a plan bank, a base
controller and the action mode of the config.

Each crawl is one episode long and starts from the nominal stance at the origin. Its body
displacement is drawn within a range; the §5.1.2 curriculum (learn/curriculum.py) is kept by
giving every plan a level, the range it was drawn with, and letting episodes use only the plans
whose level the curriculum has reached. Levels run from 0 (hold the pose, the arms step) to
`max_body_range` in the curriculum's steps, with the same number of plans per level.
"""

from __future__ import annotations

import numpy as np

from spacecrawl.plan.track import TrackPlan
from spacecrawl.geometry import euler_to_matrix
from spacecrawl.robot import RobotDescription
from spacecrawl.robot.kinematics import NumpyArmKinematics
from spacecrawl.sim.engine import BatchSim
from spacecrawl.surface import Surface
from spacecrawl.learn.targets import CrawlParams, CrawlTargets, Targets


def crawl_levels(params: CrawlParams, step: float) -> np.ndarray:
    """The body ranges (m) the curriculum steps through: 0, step, ... up to max_body_range."""
    if step <= 0 or params.max_body_range <= 0:
        return np.array([params.max_body_range])
    n = int(np.floor(params.max_body_range / step + 1e-9))
    levels = step * np.arange(n + 1)
    return levels if np.isclose(levels[-1], params.max_body_range) else np.append(levels, params.max_body_range)


def crawl_plans(desc: RobotDescription, surface: Surface | None, params: CrawlParams, levels: np.ndarray,
                per_level: int, seed: int) -> tuple[list[TrackPlan], np.ndarray]:
    """`per_level` crawls at every body range of `levels`, and each plan's level (m).

    Drawn from `seed` alone, so a run and its resume train on the same crawls."""
    rng = np.random.default_rng(seed)
    sim = BatchSim(desc, surface, n_envs=1, n_threads=1)  # the nominal stance on this surface
    kin = NumpyArmKinematics(desc, sim.model)
    ee_nom, _, _, _ = kin.forward(kin.q_nominal[None, None].repeat(desc.n_arms, 1))
    level_of = np.repeat(np.asarray(levels, float), per_level)
    n = len(level_of)
    targets = CrawlTargets(n, ee_nom[0], sim.surface, params, rng)
    ids = np.arange(n)
    base = np.repeat(sim.base_pos, n, 0)
    ee = np.repeat(sim.ee_pos, n, 0)
    ee[..., 2] = sim.surface.height(ee[..., 0], ee[..., 1])
    approach = rng.uniform(size=n) < params.approach_share
    # an approach starts approach_height above its landing pose (CrawlTargets.reset lowers p0 by it)
    start = base + np.where(approach[:, None], [0.0, 0.0, params.approach_height], 0.0)
    for level in np.unique(level_of):  # one draw per level: the range is per call
        sel = ids[level_of == level]
        targets.reset(sel, start[sel], np.zeros(len(sel)), ee[sel], float(level), approach=approach[sel])

    dt = 1.0 / desc.policy_hz
    t = np.arange(int(round(params.episode_s / dt)) + 1) * dt
    samples = [targets.sample(np.full(n, tk)) for tk in t]
    plans = [_plan(desc, sim.surface, t, samples, i, f"crawl_{i:03d}") for i in range(n)]
    return plans, level_of


def _plan(desc: RobotDescription, surface: Surface, t: np.ndarray, samples: list[Targets], i: int,
          name: str) -> TrackPlan:
    """Plan i of the sampled crawl targets."""
    get = lambda f: np.stack([getattr(s, f)[i] for s in samples])  # noqa: E731
    rot = get("base_rot")
    yaw = np.unwrap(np.arctan2(rot[:, 1, 0], rot[:, 0, 0]))
    euler = np.stack([np.zeros_like(yaw), np.zeros_like(yaw), yaw], -1)
    omega = np.zeros((len(t), 3))
    omega[:, 2] = np.gradient(yaw, t)
    acc = get("base_acc")
    # the thrust that gives the target body acceleration, in the target body frame (m a): what a
    # plan's thrust is, for a target without contact forces
    thrust_body = desc.total_mass * np.einsum("kji,kj->ki", euler_to_matrix(euler), acc)
    ee_pos = get("ee_pos")
    return TrackPlan(t=t, base_pos=get("base_pos"), base_euler=euler, base_vel=get("base_vel"), base_omega=omega,
                     thrust_body=thrust_body, ee_pos=ee_pos, ee_force=np.zeros_like(ee_pos),
                     contact=get("contact").astype(bool), arm_names=tuple(desc.arm_names), robot=desc, surface=surface,
                     name=name, base_acc=acc)
