"""Dock commands from the gait, gated on arrival: the same rule in training (env.py) and in
deployment (learn/controller.py), vectorized over environments with per-environment clocks.

The simulator captures any EE within 2 cm of the surface and welds it where it is, so commanding
'dock' from the first instant of a planned contact would hold a lagging EE up to 2 cm above the
surface for the whole stance. As for the classical baselines (control/docking.py), engagement is
requested from the planned contact start on but only once the EE is within `tolerance` of its
target, or `timeout` s after the contact start; release is immediate at a planned swing start.
"""

from __future__ import annotations

import numpy as np


class ArrivalDockGate:
    def __init__(self, n_envs: int, n_arms: int, tolerance: float = 0.006, timeout: float = 0.5):
        self.tolerance, self.timeout = tolerance, timeout
        self.contact_start = np.full((n_envs, n_arms), -np.inf)
        self.prev_contact = np.zeros((n_envs, n_arms), bool)

    def reset(self, ids: np.ndarray, contact: np.ndarray) -> None:
        """Envs `ids` start a run; contacts they start in count as long begun (already docked)."""
        self.contact_start[ids] = -np.inf
        self.prev_contact[ids] = contact

    def __call__(self, t: np.ndarray, contact: np.ndarray, ee_pos: np.ndarray, ee_target: np.ndarray,
                 docked: np.ndarray) -> np.ndarray:
        """(N, zeta) dock commands at times t (N,)."""
        contact = np.asarray(contact, bool)
        started = contact & ~self.prev_contact
        self.contact_start = np.where(started, np.asarray(t, float)[:, None], self.contact_start)
        self.prev_contact = contact.copy()
        arrived = np.linalg.norm(ee_pos - ee_target, axis=-1) <= self.tolerance
        late = np.asarray(t, float)[:, None] - self.contact_start >= self.timeout
        return contact & (docked | arrived | late)
