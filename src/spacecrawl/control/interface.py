"""The contract every tracking controller follows (diff IK, impedance, learned policy).

At the policy rate (50 Hz) a controller receives the simulated robot state and the plan's
targets for the current time, and returns joint position targets for every arm joint, a
signed thrust per body axis, and dock commands. Everything is batched over N environments.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from spacecrawl.plan.targets import Targets  # noqa: F401  (the targets a controller acts on)


@dataclass
class RobotState:
    """What a controller may read of the robot (all in the target frame O unless noted)."""

    t: float | np.ndarray  # s since the start of the maneuver: a scalar, or (N,), one clock per environment
    base_pos: np.ndarray  # (N, 3)
    base_quat: np.ndarray  # (N, 4) w, x, y, z, body -> O
    base_lin_vel: np.ndarray  # (N, 3)
    base_ang_vel: np.ndarray  # (N, 3) in O
    joint_pos: np.ndarray  # (N, zeta*n) arm-major
    joint_vel: np.ndarray  # (N, zeta*n)
    ee_pos: np.ndarray  # (N, zeta, 3)
    ee_quat: np.ndarray  # (N, zeta, 4)
    docked: np.ndarray  # (N, zeta) bool

    @classmethod
    def from_sim(cls, sim, t: float) -> "RobotState":
        return cls(t, sim.base_pos, sim.base_quat, sim.base_lin_vel, sim.base_ang_vel, sim.joint_pos,
                   sim.joint_vel, sim.ee_pos, sim.ee_quat, sim.docked)


@dataclass
class Command:
    joint_targets: np.ndarray  # (N, zeta*n) rad, PD position targets
    thrust: np.ndarray  # (N, 3) N, signed force per body axis
    dock: np.ndarray  # (N, zeta) bool: True = keep/engage the dock
    joint_torque: np.ndarray | None = None  # (N, zeta*n) N m feed-forward (impedance); None = 0


class Controller(Protocol):
    name: str

    def reset(self, sim, plan) -> None:
        """Called once before a run with the simulator (BatchSim) and the plan being tracked
        (a TrackPlan, or a PlanBank when the environments track different plans)."""

    def act(self, state: RobotState, targets: Targets) -> Command:
        """One control decision at the policy rate."""

    def switch_plan(self, plan) -> None:
        """Track `plan` from the next step on, keeping every internal state (a replan: the new plan
        runs on the same clock and at the same rate as the one given to reset)."""
