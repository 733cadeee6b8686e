"""Robot description: a validated, immutable view of a robot config file (TOML)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from spacecrawl.config import Section, load_toml, resolve_config

THRUSTER_NAMES = ("+x", "-x", "+y", "-y", "+z", "-z")


@dataclass(frozen=True)
class Joint:
    name: str
    axis: tuple[float, float, float]
    range: tuple[float, float]
    torque_limit: float


@dataclass(frozen=True)
class Link:
    name: str
    mass: float
    length: float
    inertia: tuple[float, float, float]  # Ixx, Iyy, Izz; z along the link's length
    direction: tuple[float, float, float]  # unit vector to the next joint, link frame
    joint: Joint | None  # None: rigidly fixed to the parent


@dataclass(frozen=True)
class Mount:
    name: str
    position: tuple[float, float, float]  # arm base in the body frame
    yaw_deg: float  # rotation of the arm base about body z
    box_half_size: tuple[float, float, float]  # planner's kinematic box xi_i
    roll_deg: float = 0.0  # then about the arm's own x (its reach): 180 hangs the arm base downward
    # m: the planner keeps the EE at least this far from `position` across the body's x-y plane,
    # where a box corner would fold the arm into its base or the body; 0: no such limit
    min_reach: float = 0.0


@dataclass(frozen=True)
class RobotDescription:
    name: str
    source: str
    total_mass: float
    body_half_size: tuple[float, float, float]
    initial_height: float
    links: tuple[Link, ...]
    nominal_joints: tuple[float, ...]
    link_radius: float
    kp: float
    kd: float
    armature: float
    pad_radius: float
    pad_length: float
    pad_mass: float
    capture_distance: float
    break_force: float
    mounts: tuple[Mount, ...]
    thrust_max: tuple[float, ...]  # order THRUSTER_NAMES
    integrator: str
    timestep: float
    control_hz: float
    policy_hz: float
    orbit_enabled: bool
    orbit_altitude_km: float

    @property
    def arm_names(self) -> tuple[str, ...]:
        return tuple(m.name for m in self.mounts)

    @property
    def n_arms(self) -> int:
        return len(self.mounts)

    @property
    def joints(self) -> tuple[Joint, ...]:
        return tuple(link.joint for link in self.links if link.joint is not None)

    @property
    def n_joints(self) -> int:
        """Joints per arm."""
        return len(self.joints)

    @property
    def arm_mass(self) -> float:
        return sum(link.mass for link in self.links) + self.pad_mass

    @property
    def body_mass(self) -> float:
        return self.total_mass - self.n_arms * self.arm_mass

    @property
    def substeps(self) -> int:
        """Physics steps per policy step."""
        return int(round(1.0 / (self.policy_hz * self.timestep)))

    @property
    def action_size(self) -> int:
        return self.n_arms * self.n_joints + 3

    def with_changes(self, **kw) -> "RobotDescription":
        """A modified copy (used for variants such as a different timestep)."""
        return replace(self, **kw)


def load_robot(name_or_path: str | Path = "reference") -> RobotDescription:
    """Load and validate a robot config: a built-in name ('reference', 'three_arm') or a path."""
    path = resolve_config(name_or_path, "robots")
    return parse_robot(load_toml(path, "robots"), str(path))


def parse_robot(data: dict, source: str = "<robot>") -> RobotDescription:
    top = Section(data, "", source)
    name = top.string("name")
    total_mass = top.number("total_mass", positive=True)

    body = top.section("body")
    half = body.vector("half_size", 3, positive=True)
    h0 = body.number("initial_height", positive=True)
    body.done()

    arm = top.section("arm")
    links = []
    for ls in arm.sections("links"):
        joint = None
        if ls.has("joint"):
            js = ls.section("joint")
            rng = js.vector("range", 2)
            if rng[0] >= rng[1]:
                js.fail(f"{js.where}.range", f"must be [low, high] with low < high (got {list(rng)})")
            joint = Joint(js.string("name"), _unit(js, "axis"), rng, js.number("torque_limit", positive=True))
            js.done()
        inertia = ls.vector("inertia", 3, positive=True)
        ixx, iyy, izz = inertia
        if ixx + iyy < izz or ixx + izz < iyy or iyy + izz < ixx:
            ls.fail(f"{ls.where}.inertia", f"violates the triangle inequality (got {list(inertia)})")
        links.append(Link(ls.string("name"), ls.number("mass", positive=True), ls.number("length", positive=True),
                          inertia, _unit(ls, "direction"), joint))
        ls.done()
    n_joints = sum(1 for link in links if link.joint is not None)
    if n_joints == 0:
        arm.fail(f"{arm.where}.links", "must contain at least one link with a joint")
    if links[0].joint is not None:
        arm.fail(f"{arm.where}.links[0]", "must be the fixed arm base (no joint)")
    nominal = arm.vector("nominal_joints", n_joints)
    radius = arm.number("link_radius", positive=True)
    pd = arm.section("pd")
    kp, kd = pd.number("stiffness", positive=True), pd.number("damping", nonneg=True)
    armature = pd.number("armature", 0.0, nonneg=True)
    pd.done()
    arm.done()

    dock = top.section("dock")
    pad_r, pad_l = dock.number("pad_radius", positive=True), dock.number("pad_length", positive=True)
    pad_m = dock.number("pad_mass", 0.0, nonneg=True)
    capture, brk = dock.number("capture_distance", positive=True), dock.number("break_force", positive=True)
    dock.done()

    mounts = []
    for ms in top.sections("mounts"):
        mounts.append(Mount(ms.string("name"), ms.vector("position", 3), ms.number("yaw_deg"),
                            ms.vector("box_half_size", 3, positive=True), ms.number("roll_deg", 0.0),
                            ms.number("min_reach", 0.0, nonneg=True)))
        ms.done()
    names = [m.name for m in mounts]
    if len(set(names)) != len(names):
        top.fail("mounts", f"arm names must be unique (got {names})")

    th = top.section("thrusters")
    thrust_max = th.vector("max_force", 6, nonneg=True)
    th.done()

    sim = top.section("simulation")
    integrator = sim.string("integrator", "RK4", choices=("RK4", "implicitfast", "Euler", "implicit"))
    dt = sim.number("timestep", positive=True)
    control_hz, policy_hz = sim.number("control_hz", positive=True), sim.number("policy_hz", positive=True)
    ratio = 1.0 / (policy_hz * dt)
    if abs(ratio - round(ratio)) > 1e-6:
        sim.fail("simulation.timestep", f"must divide the policy period 1/{policy_hz} s (got {dt})")
    if control_hz * dt > 1.0 + 1e-9:
        sim.fail("simulation.timestep", f"must be at most the PD period 1/{control_hz} s (got {dt})")
    sim.done()

    orbit = top.section("orbit", {})
    orbit_on = orbit.boolean("enabled", False)
    alt = orbit.number("altitude_km", 400.0, positive=True)
    orbit.done()
    top.done()

    desc = RobotDescription(
        name=name, source=source, total_mass=total_mass, body_half_size=half, initial_height=h0,
        links=tuple(links), nominal_joints=nominal, link_radius=radius, kp=kp, kd=kd, armature=armature,
        pad_radius=pad_r, pad_length=pad_l, pad_mass=pad_m, capture_distance=capture, break_force=brk,
        mounts=tuple(mounts), thrust_max=thrust_max, integrator=integrator, timestep=dt,
        control_hz=control_hz, policy_hz=policy_hz, orbit_enabled=orbit_on, orbit_altitude_km=alt)
    if desc.body_mass <= 0:
        top.fail("total_mass", f"leaves no mass for the body ({total_mass} kg total, arms "
                               f"{desc.n_arms} x {desc.arm_mass:.3f} kg)")
    return desc


def _unit(sec: Section, key: str) -> tuple[float, float, float]:
    v = np.array(sec.vector(key, 3))
    n = np.linalg.norm(v)
    if n < 1e-9:
        sec.fail(f"{sec.where}.{key}", "must be a non-zero vector")
    return tuple(float(x) for x in v / n)
