"""Docking mechanism logic per end-effector: capture, hold, release, break-away.

The hold itself is a MuJoCo weld between the EE pad and a mocap anchor placed where the pad
was captured (see robot/model_builder.py); this class decides when it is active.
A dock that broke away stays open until its command goes to 'release' and back to 'dock',
so a controller that keeps commanding 'dock' does not silently re-grab.

The state is torch tensors on the simulator's device, so that the warp backend keeps it on the
GPU with the physics (no host round trip per step).
"""

from __future__ import annotations

import torch


class DockState:
    def __init__(self, n_envs: int, n_arms: int, capture_distance: float, break_force: float,
                 device: str | torch.device = "cpu", dtype: torch.dtype = torch.float64):
        self.capture_distance = capture_distance
        b = dict(dtype=torch.bool, device=device)
        self.break_force = torch.full((n_arms,), float(break_force), dtype=dtype, device=device)  # N per arm (a fault may weaken one)
        self.blocked = torch.zeros((n_envs, n_arms), **b)  # docks that cannot engage now (a failed mechanism)
        self.docked = torch.zeros((n_envs, n_arms), **b)
        self.latched = torch.zeros((n_envs, n_arms), **b)  # broke away, waiting for a release command
        self.peak_force = torch.zeros((n_envs, n_arms), dtype=dtype, device=device)

    def reset(self, ids: torch.Tensor) -> None:
        self.docked[ids] = False
        self.latched[ids] = False
        self.peak_force[ids] = 0.0

    def command(self, want: torch.Tensor) -> torch.Tensor:
        """The dock commands of a step, (N, zeta): docks not wanted release, and a release command
        clears a broken dock's latch. Returns the (N, zeta) releases."""
        released = self.docked & ~want
        self.docked &= want
        self.latched &= want
        return released

    def engage(self, ids: torch.Tensor, want: torch.Tensor, gap: torch.Tensor, force: bool = False) -> torch.Tensor:
        """Docks of envs `ids` that engage now: wanted, free, not latched, within capture. Returns (len(ids), zeta)."""
        in_range = gap.abs() <= self.capture_distance
        new = want & ~self.docked[ids] & ~self.latched[ids] & ~self.blocked[ids] & (in_range | force)
        self.docked[ids] |= new
        return new

    def check_break(self, force_norm) -> torch.Tensor:
        """Open docks whose hold force exceeds the limit; returns the (N, zeta) break events."""
        force_norm = torch.as_tensor(force_norm, dtype=self.peak_force.dtype, device=self.peak_force.device)
        held = torch.where(self.docked, force_norm, 0.0)
        torch.maximum(self.peak_force, held, out=self.peak_force)
        broken = self.docked & (force_norm > self.break_force)
        self.docked &= ~broken
        self.latched |= broken
        return broken
