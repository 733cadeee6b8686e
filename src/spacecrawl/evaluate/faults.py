"""The fault catalog: one small named object per fault, each changing the simulation the way its
name says, for `spacecrawl faults` (and run_tracking(fault=...)).

A fault may change the simulated robot (`system_mass_scale`, which the controller is not told;
`edit_model`), add observation noise (`noise`), act on the simulator before every step
(`before_step`: thrusters, external force, docks) and delay commands (`latency_steps`). Adding a
fault is one class here and one entry in FAULTS (or CHANGES, the catalog of environment changes,
whose entries give events: evaluate/events.py).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import torch

from spacecrawl.control.randomize import NoiseConfig, Randomization
from spacecrawl.evaluate.events import Events, GoalChange, Keepout, touchdowns
from spacecrawl.robot.description import RobotDescription

IMPULSE_STEP_S = 0.1  # s over which the impulse's force acts (the 30 N s arrive as 300 N for 0.1 s)


@dataclass
class Fault:
    name: str = "none"
    description: str = "no fault"

    def system_mass_scale(self) -> float:
        """The simulated robot's system mass over its config's (sim/engine.py `scale_mass`: the
        controller is not told)."""
        return 1.0

    def edit_model(self, model, desc: RobotDescription) -> None:
        """Changes to the built MjModel (before the simulator's batch is made)."""

    def noise(self, spec: Randomization | None) -> Randomization | None:
        """The run's randomization and observation noise."""
        return spec

    def latency_steps(self, policy_hz: float) -> int:
        return 0

    def setup(self, plan) -> None:
        """Read what the fault needs from the (subsampled) plan, e.g. when a touchdown happens."""

    def before_step(self, sim, t: float) -> None:
        """Act on the simulator before the step that starts at time t."""

    def events(self, plan) -> Events | None:
        """Events in the environment during the run (evaluate/events.py), read from the plan."""
        return None


@dataclass
class ThrusterDead(Fault):
    name: str = "thruster-dead"
    description: str = "the +x thruster delivers nothing for the whole run"
    thruster: int = 0  # +x

    def before_step(self, sim, t: float) -> None:
        sim.thruster_scale[:, self.thruster] = 0.0


@dataclass
class ThrusterStuck(Fault):
    name: str = "thruster-stuck"
    description: str = "the +x thruster stuck on at 20 % of its limit for 2 s"
    thruster: int = 0
    share: float = 0.2
    start_s: float = 5.0
    duration_s: float = 2.0

    def before_step(self, sim, t: float) -> None:
        on = self.start_s <= t < self.start_s + self.duration_s
        sim.thruster_bias[:, self.thruster] = self.share * sim.thrust_max[self.thruster] if on else 0.0


@dataclass
class Impulse(Fault):
    name: str = "impulse"
    description: str = "a 30 N s impulse on the body (along +y) in the middle of a swing"
    impulse_Ns: float = 30.0
    direction: tuple[float, float, float] = (0.0, 1.0, 0.0)
    at_s: float = -1.0  # set from the plan: the middle of the first swing

    def setup(self, plan) -> None:
        swinging = ~plan.contact.all(axis=1)
        idx = np.flatnonzero(swinging)
        if len(idx):
            rest = swinging[idx[0]:]
            end = idx[0] + (int(np.argmax(~rest)) if not rest.all() else len(rest))  # the first swing's end
            self.at_s = float(plan.t[(idx[0] + end) // 2])

    def before_step(self, sim, t: float) -> None:
        on = self.at_s >= 0 and self.at_s <= t < self.at_s + IMPULSE_STEP_S
        force = self.impulse_Ns / IMPULSE_STEP_S * np.asarray(self.direction) if on else np.zeros(3)
        sim.external_wrench[:, :3] = torch.as_tensor(force, dtype=sim.external_wrench.dtype)


@dataclass
class DockNoEngage(Fault):
    name: str = "dock-no-engage"
    description: str = "the LF dock fails to engage at its first touchdown (blocked for 1.5 s)"
    arm: str = "LF"
    window_s: tuple[float, float] = (-0.5, 1.0)  # about the planned touchdown
    touchdown_s: float = -1.0

    def setup(self, plan) -> None:
        self.touchdown_s = first_touchdown(plan, self.arm)

    def before_step(self, sim, t: float) -> None:
        a = sim.desc.arm_names.index(self.arm)
        lo, hi = self.touchdown_s + self.window_s[0], self.touchdown_s + self.window_s[1]
        sim.docks.blocked[:, a] = self.touchdown_s >= 0 and lo <= t < hi


@dataclass
class DockWeak(Fault):
    name: str = "dock-weak"
    description: str = "the LF dock breaks away at 50 N"
    arm: str = "LF"
    break_force_N: float = 50.0

    def before_step(self, sim, t: float) -> None:
        sim.docks.break_force[sim.desc.arm_names.index(self.arm)] = self.break_force_N


@dataclass
class MassError(Fault):
    name: str = "mass-error"
    description: str = "+20 % system mass (on the body) that the controller does not know"
    scale: float = 1.2

    def system_mass_scale(self) -> float:
        return self.scale


@dataclass
class Noise2x(Fault):
    name: str = "noise-2x"
    description: str = "twice the Appendix A.3 sensor noise on everything the controller observes"
    factor: float = 2.0

    def noise(self, spec: Randomization | None) -> Randomization | None:
        n = NoiseConfig()
        doubled = NoiseConfig(**{k: self.factor * getattr(n, k) for k in n.__dataclass_fields__})
        if spec is None:  # noise only, no other randomization
            return Randomization(init_body_pos=(0.0, 0.0, 0.0), init_joint=0.0, mass=0.0, noise=doubled)
        return replace(spec, noise=doubled)


@dataclass
class WeakArm(Fault):
    name: str = "weak-arm"
    description: str = "the LF arm's joints at half their torque limits"
    arm: str = "LF"
    factor: float = 0.5

    def edit_model(self, model, desc: RobotDescription) -> None:
        for j in desc.joints:
            a = model.actuator(f"{self.arm}_{j.name}").id
            model.actuator_forcerange[a] *= self.factor


@dataclass
class Latency(Fault):
    name: str = "latency"
    description: str = "40 ms between a measurement and its command reaching the robot"
    latency_s: float = 0.04

    def latency_steps(self, policy_hz: float) -> int:
        return int(round(self.latency_s * policy_hz))


FAULTS: dict[str, type[Fault]] = {f.name: f for f in (ThrusterDead, ThrusterStuck, Impulse, DockNoEngage, DockWeak,
                                                        MassError, Noise2x, WeakArm, Latency)}


def first_touchdown(plan, arm: str | None = None) -> float:
    """Time of the first planned touchdown (swing -> contact) of `arm`, or of any arm; -1 if none."""
    idx = range(len(plan.arm_names)) if arm is None else [plan.arm_names.index(arm)]
    times = [plan.t[td[0]] for a in idx if len(td := touchdowns(plan, a))]
    return float(min(times)) if times else -1.0


# The changes catalog (`spacecrawl faults --catalog changes`): the environment changes during the run,
# which a plan that does not change cannot answer (goal-change, keepout), or a disturbance where
# replanning must do no harm (push-approach, dock-lost).
@dataclass
class GoalChangeFault(Fault):
    name: str = "goal-change"
    description: str = "the goal moves 0.3 m across track (+y) at 8 s (at 40 % of a shorter plan)"
    move: tuple[float, float, float] = (0.0, 0.3, 0.0)
    at_s: float = 8.0

    def events(self, plan) -> Events:
        return Events(goal_changes=(GoalChange(min(self.at_s, 0.4 * float(plan.t[-1])), self.move),))


@dataclass
class KeepoutFault(Fault):
    name: str = "keepout"
    description: str = "a 12 cm keep-out on LF's first touchdown, announced 3.5 s before it"
    arm: str = "LF"
    radius_m: float = 0.12
    notice_s: float = 3.5  # a replan to the end takes 1.5-3 s on case1-x (docs/faults.md)

    def events(self, plan) -> Events:
        td = first_touchdown(plan, self.arm)
        t = max(0.0, td - self.notice_s) if td >= 0 else 0.0
        return Events(keepouts=(Keepout(t, self.radius_m, arm=self.arm),))


@dataclass
class PushApproach(Impulse):
    name: str = "push-approach"
    description: str = "a 30 N s impulse (+y) halfway through the free flight, before the first touchdown"

    def setup(self, plan) -> None:
        td = first_touchdown(plan)
        self.at_s = 0.5 * td if td > 0 else -1.0


@dataclass
class DockLost(DockNoEngage):
    name: str = "dock-lost"
    description: str = "the LF dock fails from its first touchdown to the end of the run"
    window_s: tuple[float, float] = (-0.5, float("inf"))


CHANGES: dict[str, type[Fault]] = {f.name: f for f in (GoalChangeFault, KeepoutFault, PushApproach, DockLost)}
CATALOGS: dict[str, dict[str, type[Fault]]] = {"faults": FAULTS, "changes": CHANGES}


def make_fault(name: str) -> Fault:
    from spacecrawl.errors import SpacecrawlError

    known = {**FAULTS, **CHANGES}
    if name not in known:
        raise SpacecrawlError(f"unknown fault '{name}' (choose from {', '.join(known)})")
    return known[name]()
