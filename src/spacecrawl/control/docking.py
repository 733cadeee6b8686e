"""Dock commands that follow the plan's gait, shared by the classical baselines.

Release is commanded exactly at each planned swing start. Engagement is requested from the planned
contact start on, but gated on the EE having reached its planned touchdown point: the simulator's
dock captures anything within its capture distance (2 cm) and welds it where it is, so a lagging
EE that is let dock on first capture would hold, for the whole contact phase, an anchor up to 2 cm
above the surface and centimetres behind the plan. If the EE has not arrived `timeout` s after the
contact start, the gate opens anyway so that the arm docks wherever the simulator can capture it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spacecrawl.control.interface import RobotState, Targets


@dataclass(frozen=True)
class DockGateOptions:
    # m, EE distance to its planned touchdown point that opens the gate (the baselines hover their
    # free EEs 3 mm above the surface, so this is 3 mm of height plus up to ~5 mm across)
    tolerance: float = 0.006
    timeout: float = 0.5  # s after the planned contact start when the gate opens regardless
    # m per control step: with settle > 0, an EE within `tolerance` docks only once it stops closing in
    # on its touchdown point by more than this per step, i.e. at its closest approach rather than at the
    # first step inside the tolerance. 0: dock at the first step inside.
    settle: float = 0.0


class DockGate:
    def __init__(self, n_envs: int, n_arms: int, options: DockGateOptions | None = None):
        self.options = options or DockGateOptions()
        self.contact_start = np.full((n_envs, n_arms), -np.inf)  # time the current planned contact began
        self.prev_contact: np.ndarray | None = None
        self.prev_distance = np.full((n_envs, n_arms), np.inf)

    def __call__(self, state: RobotState, targets: Targets) -> np.ndarray:
        """(N, zeta) dock commands for this step."""
        contact = np.asarray(targets.contact, bool)
        if self.prev_contact is None:
            self.prev_contact = contact.copy()  # contacts the run starts in are already docked
        started = contact & ~self.prev_contact
        self.contact_start[started] = targets.t
        self.prev_contact = contact.copy()
        o = self.options
        distance = np.linalg.norm(state.ee_pos - targets.ee_pos, axis=-1)
        arrived = distance <= o.tolerance
        if o.settle > 0.0:
            arrived &= self.prev_distance - distance < o.settle
        self.prev_distance = distance
        late = targets.t - self.contact_start >= o.timeout
        return contact & (state.docked | arrived | late)
