"""Docking mechanism logic per end-effector: capture, hold, release, break-away.

The hold itself is a MuJoCo weld between the EE pad and a mocap anchor placed where the pad
was captured (see robot/model_builder.py); this class decides when it is active.
A dock that broke away stays open until its command goes to 'release' and back to 'dock',
so a controller that keeps commanding 'dock' does not silently re-grab.
"""

from __future__ import annotations

import numpy as np


class DockState:
    def __init__(self, n_envs: int, n_arms: int, capture_distance: float, break_force: float):
        self.capture_distance = capture_distance
        self.break_force = np.full(n_arms, float(break_force))  # N per arm (a fault may weaken one)
        self.blocked = np.zeros((n_envs, n_arms), bool)  # docks that cannot engage now (a failed mechanism)
        self.docked = np.zeros((n_envs, n_arms), bool)
        self.latched = np.zeros((n_envs, n_arms), bool)  # broke away, waiting for a release command
        self.peak_force = np.zeros((n_envs, n_arms))

    def reset(self, ids: np.ndarray) -> None:
        self.docked[ids] = False
        self.latched[ids] = False
        self.peak_force[ids] = 0.0

    def release(self, mask: np.ndarray) -> None:
        self.docked &= ~mask

    def engage(self, ids: np.ndarray, want: np.ndarray, gap: np.ndarray, force: bool = False) -> np.ndarray:
        """Docks of envs `ids` that engage now: wanted, free, not latched, within capture. Returns (len(ids), zeta)."""
        self.latched[ids] &= want  # a release command clears the latch
        in_range = np.abs(gap) <= self.capture_distance
        new = want & ~self.docked[ids] & ~self.latched[ids] & ~self.blocked[ids] & (in_range | force)
        self.docked[ids] |= new
        return new

    def check_break(self, force_norm: np.ndarray) -> np.ndarray:
        """Open docks whose hold force exceeds the limit; returns the (N, zeta) break events."""
        held = np.where(self.docked, force_norm, 0.0)
        np.maximum(self.peak_force, held, out=self.peak_force)
        broken = self.docked & (force_norm > self.break_force)
        self.docked &= ~broken
        self.latched |= broken
        return broken
