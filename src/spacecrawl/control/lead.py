"""The impedance baseline fed a short preview of the plan: the base of the learned controller.

The joint servos (kp = 100, kd = 10) and the body's response to the docked arms lag the reference
by a few control steps, so a controller fed the plan at t_k is measured behind it at t_(k+1)
(the lag the paper reports for its policy). Feeding the body targets `lead_base_s` and the free EE
targets `lead_ee_s` ahead compensates most of it; the dock schedule stays on the plan's own clock
(contact flags at t_k), so the gait is the plan's.

Two landing refinements, both options of the baselines' own code (off in the baselines):
`DiffIKGains.hover_taper` lowers a free EE's hover as it closes in on its touchdown point, and
`DockGateOptions.settle` docks it at its closest approach instead of the first step inside the
gate's `tolerance`. The stance error of an arm is fixed where its dock engages, so these decide
most of an arm's mean error.

Chosen by validation on library plans (learn/plan_library.py), not on the evaluation cases:
see configs/training/cpu.toml.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from spacecrawl.control.diffik import DiffIKGains
from spacecrawl.control.docking import DockGateOptions
from spacecrawl.control.impedance import ImpedanceController
from spacecrawl.control.interface import Command, RobotState
from spacecrawl.plan.targets import Targets


@dataclass(frozen=True)
class LeadOptions:
    lead_base_s: float = 0.0  # s, body pose / velocity targets this far ahead of t_k
    lead_ee_s: float = 0.0  # s, EE position targets this far ahead (their feed-forward rates stay at t_k)
    hover_taper: float = DiffIKGains.hover_taper  # see control/diffik.py
    # s, the body lead while no arm is docked (free flight, where thrust alone moves the body and
    # answers without the docked arms' lag); negative: lead_base_s throughout
    free_lead_base_s: float = -1.0
    gate: DockGateOptions = DockGateOptions()  # the dock gate (control/docking.py)

    @classmethod
    def from_json(cls, d: dict) -> "LeadOptions":
        """From policy.json's "base" (`dataclasses.asdict` of these options); an export whose gate
        fields are flat (dock_tolerance, dock_settle, dock_widen) reads the same."""
        d = dict(d)
        gate = dict(d.pop("gate", {}))
        for key in DockGateOptions.__dataclass_fields__:
            if f"dock_{key}" in d:
                gate[key] = d.pop(f"dock_{key}")
        return cls(**d, gate=DockGateOptions(**gate))


class LeadImpedanceController(ImpedanceController):
    """Impedance control on previewed targets (LeadOptions() is exactly the impedance baseline)."""

    name = "impedance-lead"

    def __init__(self, options: LeadOptions | None = None):
        self.lead = options or LeadOptions()
        super().__init__(DiffIKGains(hover_taper=self.lead.hover_taper, dock_gate=self.lead.gate))

    def reset(self, sim, plan) -> None:
        super().reset(sim, plan)
        self.base_steps = int(round(self.lead.lead_base_s / self.bank.dt))
        self.ee_steps = int(round(self.lead.lead_ee_s / self.bank.dt))
        free = self.lead.free_lead_base_s
        self.free_base_steps = self.base_steps if free < 0 else int(round(free / self.bank.dt))

    def act(self, state: RobotState, targets: Targets) -> Command:
        if self.base_steps == 0 and self.ee_steps == 0 and self.free_base_steps == 0:
            return super().act(state, targets)
        flying = None  # only asked for where the free-flight lead differs
        if self.free_base_steps != self.base_steps:
            flying = ~np.asarray(state.docked, bool).reshape(len(state.base_pos), -1).any(1)
        return super().act(state, self.previewed(targets, flying))

    def previewed(self, targets: Targets, flying: np.ndarray | None = None) -> Targets:
        """Body targets base_steps (free_base_steps where `flying`: no arm docked) and EE targets
        ee_steps ahead (held at each plan's end); gait, forces and the feed-forward rates at t_k."""
        targets = self.bank.complete(targets)
        pid, k = targets.plan_id, targets.k
        last = self.bank.last(pid)
        lead = self.base_steps if flying is None else np.where(flying, self.free_base_steps, self.base_steps)
        kb, ke = np.minimum(k + lead, last), np.minimum(k + self.ee_steps, last)
        g = self.bank.gather
        return replace(targets, base_pos=g("base_pos", pid, kb), base_euler=g("base_euler", pid, kb),
                       base_vel=g("base_vel", pid, kb), base_omega=g("base_omega", pid, kb),
                       ee_pos=g("ee_pos", pid, ke))
