"""One plan bank: plans stacked into padded (P, K_max, ...) arrays, so that the targets of many
environments, each at its own plan and sample, are gathered in one call. NumPy view (`targets`,
`sample`) for the classical controllers and deployment; torch view (`on(device)`) for training on
the simulator's device.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch

from spacecrawl.errors import SpacecrawlError
from spacecrawl.geometry import euler_to_matrix
from spacecrawl.geometry import tensors as torch_geometry
from spacecrawl.plan.targets import Targets
from spacecrawl.plan.track import TrackPlan


SAMPLE_KEYS = ("base_pos", "base_euler", "base_vel", "ee_pos", "contact", "thrust_body")  # what `sample` reads


class PlanBank:
    """Plans stacked into (P, K_max, ...) arrays (each padded with its last sample), so that the
    targets of many environments, each at its own plan and sample, are gathered in one call."""

    KEYS = ("base_pos", "base_euler", "base_vel", "base_omega", "thrust_body", "ee_pos", "ee_force", "contact",
            "ee_vel", "ee_acc", "body_acc")

    def __init__(self, plans: "list[TrackPlan] | TrackPlan"):
        plans = [plans] if isinstance(plans, TrackPlan) else list(plans)
        if not plans:
            raise SpacecrawlError("a plan bank needs at least one plan")
        self.plans = plans
        self.lengths = np.array([p.n_samples for p in plans])
        self.t0 = np.array([float(p.t[0]) for p in plans])
        self.dt = plans[0].dt
        K = int(self.lengths.max())
        self.arrays: dict[str, np.ndarray] = {}
        for key in self.KEYS:
            rows = []
            for p in plans:  # construction only: a loop over plans, never over environments
                a = np.asarray(getattr(p, key))
                rows.append(np.concatenate([a, np.repeat(a[-1:], K - len(a), axis=0)], 0))
            self.arrays[key] = np.stack(rows)
        self.arrays["contact"] = self.arrays["contact"].astype(bool)

    @classmethod
    def of(cls, plan: "PlanBank | TrackPlan | list[TrackPlan]") -> "PlanBank":
        return plan if isinstance(plan, PlanBank) else cls(plan)

    def last(self, plan_id: np.ndarray) -> np.ndarray:
        return self.lengths[plan_id] - 1

    def gather(self, key: str, plan_id: np.ndarray, k: np.ndarray) -> np.ndarray:
        """One series of plan `plan_id[e]` at sample `k[e]`, held at the plan's last sample after its end."""
        return self.arrays[key][plan_id, np.minimum(k, self.lengths[plan_id] - 1)]

    def complete(self, targets: Targets) -> Targets:
        """Targets with their plan index, sample and the plan's derived rates filled in where missing
        (a Targets built by hand has only the sampled arrays and the time)."""
        if targets.plan_id is not None and targets.k is not None and targets.ee_vel is not None:
            return targets
        n = len(targets.base_pos)
        pid = np.zeros(n, int) if targets.plan_id is None else np.asarray(targets.plan_id, int)
        k = (np.rint((np.broadcast_to(np.asarray(targets.t, float), (n,)) - self.t0[pid]) / self.dt).astype(int)
             if targets.k is None else np.asarray(targets.k, int))
        k = np.maximum(k, 0)
        acc = targets.base_acc if targets.base_acc is not None else self.gather("body_acc", pid, k)
        return replace(targets, plan_id=pid, k=k, base_acc=acc, ee_vel=self.gather("ee_vel", pid, k),
                       ee_acc=self.gather("ee_acc", pid, k))

    def targets(self, plan_id: np.ndarray, k: np.ndarray) -> Targets:
        """Controller targets of every environment: plan `plan_id[e]` at sample `k[e]`; the clock
        runs on past a plan's end while its samples are held."""
        plan_id, k = np.asarray(plan_id, int), np.asarray(k, int)
        kk = np.minimum(k, self.lengths[plan_id] - 1)
        g = {key: a[plan_id, kk] for key, a in self.arrays.items()}
        return Targets(t=self.t0[plan_id] + k * self.dt, base_pos=g["base_pos"], base_euler=g["base_euler"],
                       base_vel=g["base_vel"], base_omega=g["base_omega"], ee_pos=g["ee_pos"],
                       contact=g["contact"], thrust_body=g["thrust_body"], ee_force=g["ee_force"],
                       base_acc=g["body_acc"], ee_vel=g["ee_vel"], ee_acc=g["ee_acc"], plan_id=plan_id, k=k)

    def sample(self, plan_id, k) -> Targets:
        """Targets of plan `plan_id[e]` at sample `k[e]` (held at the plan's last sample after its end).
        NumPy indices give NumPy targets; tensor indices give tensors on their device (`on`)."""
        if torch.is_tensor(plan_id):
            return self.on(plan_id.device).sample(plan_id, k)
        g = {key: self.gather(key, plan_id, k) for key in SAMPLE_KEYS}
        return Targets(base_pos=g["base_pos"], base_rot=euler_to_matrix(g["base_euler"]), base_vel=g["base_vel"],
                       ee_pos=g["ee_pos"], contact=g["contact"].astype(bool), thrust_body=g["thrust_body"])

    def on(self, device: str | torch.device, dtype: torch.dtype = torch.float64) -> "TensorPlanBank":
        """The bank's arrays as tensors on `device` (made once per device and dtype)."""
        key = (str(torch.device(device)), dtype)
        cache = self.__dict__.setdefault("_tensor_banks", {})
        if key not in cache:
            cache[key] = TensorPlanBank(self, torch.device(device), dtype)
        return cache[key]


class TensorPlanBank:
    """A PlanBank's padded (P, K_max, ...) arrays as tensors on a device: the targets of many
    environments gathered where they are simulated, without a host round trip."""

    def __init__(self, bank: PlanBank, device: torch.device, dtype: torch.dtype):
        self.dtype, self.dt = dtype, bank.dt
        self.arrays = {k: torch.as_tensor(v, device=device).to(torch.bool if v.dtype == bool else dtype)
                       for k, v in bank.arrays.items()}
        self.lengths = torch.as_tensor(bank.lengths, dtype=torch.long, device=device)
        self.t0 = torch.as_tensor(bank.t0, dtype=dtype, device=device)

    def gather(self, key: str, plan_id: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        return self.arrays[key][plan_id, torch.minimum(k, self.lengths[plan_id] - 1)]

    def sample(self, plan_id: torch.Tensor, k: torch.Tensor) -> Targets:
        g = {key: self.gather(key, plan_id, k) for key in SAMPLE_KEYS}
        return Targets(base_pos=g["base_pos"], base_rot=torch_geometry.euler_to_matrix(g["base_euler"]),
                       base_vel=g["base_vel"], ee_pos=g["ee_pos"], contact=g["contact"], thrust_body=g["thrust_body"])
