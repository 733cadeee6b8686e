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

import torch

from spacecrawl.geometry.tensors import DTYPE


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
    # m/s: the tolerance grows this fast from the planned contact start, so an EE that lags and swings
    # past its touchdown point docks at a closest approach a little wider than `tolerance` instead of
    # wherever it is when `timeout` opens the gate (measured up to 14 mm off). 0: a fixed tolerance.
    widen: float = 0.0


class DockGate:
    """The one dock gate: the baselines, the residual's base and the learned controllers use it.
    Batched over (N environments, zeta arms), each environment on its own clock."""

    def __init__(self, n_envs: int, n_arms: int, options: DockGateOptions | None = None,
                 device: str | torch.device = "cpu"):
        self.options = options or DockGateOptions()
        f = dict(dtype=DTYPE, device=device)
        self.contact_start = torch.full((n_envs, n_arms), -torch.inf, **f)  # when the current planned contact began
        self.prev_contact = torch.zeros((n_envs, n_arms), dtype=torch.bool, device=device)
        self.prev_distance = torch.full((n_envs, n_arms), torch.inf, **f)
        self._fresh = torch.ones(n_envs, dtype=torch.bool, device=device)  # no step since the last reset

    def reset(self, ids, contact=None) -> None:
        """Envs `ids` start a new run: the contacts of its first step count as long begun (docked),
        or those given in `contact` (len(ids), zeta), e.g. the docks that hold at the start."""
        ids = torch.as_tensor(ids, device=self.contact_start.device)
        self.contact_start[ids] = -torch.inf
        self.prev_distance[ids] = torch.inf
        if contact is None:
            self._fresh[ids] = True
        else:
            self.prev_contact[ids] = torch.as_tensor(contact, dtype=torch.bool, device=self.prev_contact.device)
            self._fresh[ids] = False

    def numpy(self, t, contact, ee_pos, ee_target, docked):
        """The gate on NumPy arrays (controllers whose math is NumPy)."""
        f = torch.as_tensor
        dev = self.contact_start.device
        out = self(f(t, dtype=DTYPE, device=dev), f(contact, dtype=torch.bool, device=dev),
                   f(ee_pos, dtype=DTYPE, device=dev), f(ee_target, dtype=DTYPE, device=dev),
                   f(docked, dtype=torch.bool, device=dev))
        return out.cpu().numpy()

    def __call__(self, t: torch.Tensor, contact: torch.Tensor, ee_pos: torch.Tensor, ee_target: torch.Tensor,
                 docked: torch.Tensor) -> torch.Tensor:
        """(N, zeta) dock commands at times t (N,), from the plan's contact flags, the EE positions and
        their targets (N, zeta, 3), and the docks that hold (N, zeta)."""
        self.prev_contact = torch.where(self._fresh[:, None], contact, self.prev_contact)
        self._fresh[:] = False
        started = contact & ~self.prev_contact
        self.contact_start = torch.where(started, t[:, None], self.contact_start)
        self.prev_contact = contact.clone()
        o = self.options
        distance = torch.linalg.norm(ee_pos - ee_target, dim=-1)
        late_s = t[:, None] - self.contact_start
        tolerance = o.tolerance
        if o.widen > 0.0:  # contact_start is -inf for docks held since the start: late anyway
            tolerance = o.tolerance + o.widen * late_s.clamp(min=0.0)
        arrived = distance <= tolerance
        if o.settle > 0.0:
            arrived &= self.prev_distance - distance < o.settle
        self.prev_distance = distance
        late = late_s >= o.timeout
        return contact & (docked | arrived | late)
