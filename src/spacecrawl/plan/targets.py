"""The one targets type: the plan at the current time, per environment, as the controllers, the
observation and the tracking errors read it. Each environment may track its own plan (`plan_id`,
an index into a PlanBank, plan/bank.py) at its own sample `k` and time `t`. Arrays are NumPy, or
torch tensors on the simulator's device (PlanBank.on); fields a reader does not need may be None.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any


@dataclass
class Targets:
    base_pos: Any  # (N, 3) target frame O
    base_vel: Any  # (N, 3)
    ee_pos: Any  # (N, zeta, 3)
    contact: Any  # (N, zeta) bool: the plan's gait (dock where True)
    t: Any = None  # (N,) s (a scalar: every environment at the same time)
    base_euler: Any = None  # (N, 3) roll, pitch, yaw; R = Rz Ry Rx
    base_rot: Any = None  # (N, 3, 3) body -> O (the observation's form of base_euler)
    base_omega: Any = None  # (N, 3) in O
    thrust_body: Any = None  # (N, 3) planned net thrust, body frame
    ee_force: Any = None  # (N, zeta, 3) planned force of the surface on each EE (O frame)
    base_acc: Any = None  # (N, 3) planned body acceleration (O frame)
    ee_vel: Any = None  # (N, zeta, 3) planned EE velocity (O frame)
    ee_acc: Any = None  # (N, zeta, 3) planned EE acceleration (O frame)
    plan_id: Any = None  # (N,) int: which plan of the bank (None: plan 0)
    k: Any = None  # (N,) int: the sample of that plan
