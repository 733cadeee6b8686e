"""Batched full-dynamics simulation of N robots (MuJoCo's `mujoco.batch`, C threads).

One `step()` is one policy step (1/policy_hz s): it applies joint position targets (PD servos),
thrust commands (split into the six thrusters) and dock commands, advances the physics, and
updates the state and events a controller or reward reads. All arrays are (N, ...) NumPy views
or copies; nothing loops over environments in Python.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import mujoco
import numpy as np
from mujoco import batch as mjbatch

from spacecrawl.errors import SpacecrawlError
from spacecrawl.frames import quat_to_matrix
from spacecrawl.robot.description import RobotDescription
from spacecrawl.robot.model_builder import build_model, nominal_qpos
from spacecrawl.sim import perturbations
from spacecrawl.sim.docking import DockState
from spacecrawl.sim.thrusters import split_thrust
from spacecrawl.surface import FlatSurface, Surface


@dataclass(frozen=True)
class SimModel:
    """How the physics is stepped, where it may differ from the robot config: the evaluation model
    is the robot config's own (the defaults); training may choose a cheaper one (a training
    config's [sim] table, chosen by measurement: see docs/experiments.md)."""

    integrator: str | None = None  # None: the robot config's (RK4)
    timestep: float | None = None  # s; None: the robot config's (5 ms). Must divide the policy period.
    contacts: str = "all"  # "all", "surface" or "body" (robot/model_builder.py build_model)
    # MuJoCo's multi-point convex collision: off, a pad docked flat on the surface reports one
    # contact instead of several (measured: 1.3x faster, tracking errors within 0.5 % of with it)
    multiccd: bool = True
    # a flat plate collides as its top face's plane (robot/model_builder.py build_model)
    plane: bool = False

    def robot(self, desc: RobotDescription) -> RobotDescription:
        changes = {}
        if self.integrator is not None:
            changes["integrator"] = self.integrator
        if self.timestep is not None:
            n = 1.0 / (desc.policy_hz * self.timestep)
            if abs(n - round(n)) > 1e-9 or round(n) < 1:
                raise ValueError(f"timestep {self.timestep} does not divide the policy period 1/{desc.policy_hz} s")
            changes["timestep"] = self.timestep
        return desc.with_changes(**changes) if changes else desc


@dataclass
class StepEvents:
    """What happened during the last step, per environment."""

    body_collision: np.ndarray  # (N,) bool: the body (box or an arm base fixed to it) touched the surface
    link_contacts: np.ndarray  # (N,) int: moving arm links (not EE pads, not arm bases) touching anything
    dock_engaged: np.ndarray  # (N, zeta) bool: a dock engaged this step
    dock_broken: np.ndarray  # (N, zeta) bool: a dock broke away this step (force over the limit)
    dock_released: np.ndarray  # (N, zeta) bool: a dock released on command this step


class BatchSim:
    """N robots of one description on one surface, stepped together on `n_threads` threads."""

    def __init__(self, desc: RobotDescription, surface: Surface | None = None, n_envs: int = 1,
                 n_threads: int = 2, orbit: bool | None = None, model: SimModel | None = None,
                 model_edit: Callable[[mujoco.MjModel], None] | None = None, backend: str = "mujoco",
                 device: str = "cpu"):
        """model: how to step the physics (default: the robot config's, the evaluation model).
        model_edit: changes the built MjModel before the batch is made (a fault, e.g. a weak arm).
        backend: "mujoco" (MuJoCo's C library, mujoco.batch) or "warp" (MuJoCo Warp on `device`,
        sim/warp_batch.py; the same model and step contract)."""
        self.sim_model = model or SimModel()
        desc = self.sim_model.robot(desc)
        self.desc = desc
        self.surface = surface or FlatSurface()
        self.model = build_model(desc, self.surface, self.sim_model.contacts, self.sim_model.plane)
        if model_edit is not None:
            model_edit(self.model)
        if not self.sim_model.multiccd:
            self.model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_MULTICCD.value
        self.n = n_envs
        self.n_threads = n_threads
        if backend == "mujoco":
            self.batch = mjbatch.Batch(self.model, nsim=n_envs, nthread=n_threads)
        elif backend == "warp":
            from spacecrawl.sim.warp_batch import WarpBatch
            self.batch = WarpBatch(self.model, n_envs, device)
        else:
            raise SpacecrawlError(f"unknown simulator backend '{backend}' (mujoco or warp)")
        self.backend = backend
        m = self.model
        self.zeta, self.nj = desc.n_arms, desc.n_joints
        self.n_arm_dof = self.zeta * self.nj
        self.substeps = desc.substeps
        self.dt = self.substeps * m.opt.timestep
        self.thrust_max = np.array(desc.thrust_max)
        # what the thrusters deliver: scale * commanded + bias, clipped to [0, limit] (faults set them)
        self.thruster_scale = np.ones((n_envs, 6))
        self.thruster_bias = np.zeros((n_envs, 6))  # N
        self.external_wrench = np.zeros((n_envs, 6))  # N, N m on the body in the target frame, held over a step

        b = self.batch
        self._qpos, self._qvel, self._ctrl = b.bind("qpos"), b.bind("qvel"), b.bind("ctrl")
        self._eq_active, self._mocap_pos, self._mocap_quat = b.bind("eq_active"), b.bind("mocap_pos"), b.bind("mocap_quat")
        self._xfrc = b.bind("xfrc_applied")
        self._qfrc = b.bind("qfrc_applied")
        self._time = b.bind("time")
        self._sens = b.bind("sensordata")

        self.body_id = m.body("body").id
        self.arm_qadr = np.array([m.jnt_qposadr[m.joint(f"{a}_{j.name}").id]
                                  for a in desc.arm_names for j in desc.joints])
        self.arm_vadr = np.array([m.jnt_dofadr[m.joint(f"{a}_{j.name}").id]
                                  for a in desc.arm_names for j in desc.joints])
        self.eq_ids = np.array([m.equality(f"{a}_dock").id for a in desc.arm_names])
        # each joint motor's torque limit (the servo's actuator range): the feed-forward torque of
        # impedance control is held within it too, so a weak arm is weak for every controller
        self.torque_limit = np.array([m.actuator_forcerange[m.actuator(f"{a}_{j.name}").id, 1]
                                      for a in desc.arm_names for j in desc.joints])
        self.mocap_ids = np.array([m.body_mocapid[m.body(f"{a}_dock").id] for a in desc.arm_names])
        self.pad_offset = desc.pad_length  # pad body origin lies this far behind the EE site, along its z

        def sens(name: str) -> slice:
            s = m.sensor(name)
            return slice(int(s.adr[0]), int(s.adr[0] + s.dim[0]))

        def gather(prefix: str) -> np.ndarray:  # (zeta, dim) sensordata indices, one fancy-index per read
            return np.array([np.arange(sens(f"{prefix}_{a}").start, sens(f"{prefix}_{a}").stop)
                             for a in desc.arm_names])

        self._s_ee_pos, self._s_ee_quat, self._s_dock_f = gather("ee_pos"), gather("ee_quat"), gather("dock_force")
        self._s_com, self._s_com_vel = sens("com"), sens("com_vel")
        self._s_pad_c = gather("pad_contact")[:, 0]
        # the body box and the arm bases fixed to it, against the surface
        fixed = [link for link in desc.links if link.joint is None]
        moving = [link for link in desc.links if link.joint is not None]
        self._s_body_c = np.array([sens(f"surface_contact_{g}").start for g in
                                   ["body"] + [f"{a}_{link.name}" for a in desc.arm_names for link in fixed]])
        self._s_link_c = np.array([sens(f"link_contact_{a}_{link.name}").start
                                   for a in desc.arm_names for link in moving])

        self.docks = DockState(n_envs, self.zeta, desc.capture_distance, desc.break_force)
        self.orbit = desc.orbit_enabled if orbit is None else orbit
        self._n_orbit = perturbations.mean_motion(desc.orbit_altitude_km)
        self._inertia_body = None  # filled lazily from the centroidal model when the orbit is on
        self.q_nominal = nominal_qpos(m, desc)
        self.reset()

    # ---------------------------------------------------------------- reset
    def reset(self, ids: np.ndarray | None = None, qpos: np.ndarray | None = None,
              qvel: np.ndarray | None = None, docked: np.ndarray | None = None) -> None:
        """Reset environments `ids` (all if None) to qpos (default: nominal stance), qvel (default 0).

        docked: (len(ids), zeta) bool, docks to engage at the reset pose, whatever the capture
            distance (a start already docked; default: none).
        """
        ids = np.arange(self.n) if ids is None else np.asarray(ids)
        self._qpos[ids] = self.q_nominal if qpos is None else qpos
        self._qvel[ids] = 0.0 if qvel is None else qvel
        self._ctrl[ids] = 0.0
        self._ctrl[np.ix_(ids, np.arange(self.n_arm_dof))] = self._qpos[ids][:, self.arm_qadr]
        self._eq_active[ids] = 0.0
        self._xfrc[ids] = 0.0
        self._qfrc[ids] = 0.0
        self._time[ids] = 0.0
        self.docks.reset(ids)
        self.batch.forward(ids, stage=mujoco.mjtStage.mjSTAGE_ACC.value)
        if docked is not None:
            self._engage(np.asarray(docked, bool), ids=ids, force=True)
        self._events = StepEvents(np.zeros(self.n, bool), np.zeros(self.n, int),
                                  np.zeros((self.n, self.zeta), bool), np.zeros((self.n, self.zeta), bool),
                                  np.zeros((self.n, self.zeta), bool))

    # ---------------------------------------------------------------- step
    def step(self, joint_targets: np.ndarray, thrust_cmd: np.ndarray, dock_cmd: np.ndarray | None = None,
             joint_torque: np.ndarray | None = None) -> StepEvents:
        """Advance one policy step.

        joint_targets: (N, zeta*n) rad, PD position targets (clipped to the joint ranges).
        thrust_cmd: (N, 3) N, signed force per body axis (split into the six, clipped to limits).
        dock_cmd: (N, zeta) bool, True = this EE should be docked. None keeps the docks as they are.
        joint_torque: (N, zeta*n) N m, feed-forward torque added to the PD servos (impedance control);
            held over the step. None: zero.
        """
        self._qfrc[:, self.arm_vadr] = 0.0 if joint_torque is None else np.clip(joint_torque, -self.torque_limit,
                                                                                  self.torque_limit)
        ctrl = self._ctrl
        ctrl[:, : self.n_arm_dof] = joint_targets
        six = split_thrust(thrust_cmd, self.thrust_max) * self.thruster_scale + self.thruster_bias
        ctrl[:, self.n_arm_dof:] = np.clip(six, 0.0, self.thrust_max)
        engaged = np.zeros((self.n, self.zeta), bool)
        released = np.zeros((self.n, self.zeta), bool)
        if dock_cmd is not None:
            dock_cmd = np.asarray(dock_cmd, bool)
            released = self.docks.docked & ~dock_cmd
            self.docks.release(released)
            engaged = self._engage(dock_cmd)
        self._eq_active[:, self.eq_ids] = self.docks.docked
        self._xfrc[:, self.body_id] = self.external_wrench
        if self.orbit:
            self._apply_orbit()
        # VEL stage: positions, velocities and their sensors are current after the step; force
        # sensors (dock hold) report the last substep's constraint forces, i.e. what just acted.
        self.batch.step(nstep=self.substeps, stage=mujoco.mjtStage.mjSTAGE_VEL.value)
        broken = self.docks.check_break(self.dock_force_norm())
        self._eq_active[:, self.eq_ids] = self.docks.docked
        s = self._sens
        self._events = StepEvents(
            body_collision=(s[:, self._s_body_c] > 0).any(axis=1),
            link_contacts=(s[:, self._s_link_c] > 0).sum(axis=1),
            dock_engaged=engaged, dock_broken=broken, dock_released=released)
        return self._events

    def _engage(self, want: np.ndarray, ids: np.ndarray | None = None, force: bool = False) -> np.ndarray:
        """Engage docks that are wanted, free, and (unless force) within capture distance of the surface,
        with the pad over the surface patch (beyond a plate's edge there is nothing to dock to)."""
        ids = np.arange(self.n) if ids is None else ids
        ee = self.ee_pos[ids]
        gap = ee[..., 2] - self.surface.height(ee[..., 0], ee[..., 1])
        gap = np.where(self.surface.contains(ee[..., 0], ee[..., 1]), gap, np.inf)
        new = self.docks.engage(ids, want, gap, force)
        if new.any():
            e, a = np.nonzero(new)
            env = ids[e]
            quat = self.ee_quat[env, a]
            zaxis = quat_to_matrix(quat)[..., :, 2]
            self._mocap_pos[env, self.mocap_ids[a]] = self.ee_pos[env, a] - self.pad_offset * zaxis
            self._mocap_quat[env, self.mocap_ids[a]] = quat
            self._eq_active[:, self.eq_ids] = self.docks.docked
        full = np.zeros((self.n, self.zeta), bool)
        full[ids] = new
        return full

    def _apply_orbit(self) -> None:
        if self._inertia_body is None:
            from spacecrawl.robot.centroidal import centroidal_model
            self._inertia_body = centroidal_model(self.desc).inertia
        mass = float(self.model.body_mass.sum())
        R = self.base_rotation
        f = perturbations.cw_force(mass, self.base_pos, self.base_lin_vel, self._n_orbit)
        tau = perturbations.gravity_gradient_torque(self._inertia_body, R, self._n_orbit)
        self._xfrc[:, self.body_id, :3] += f  # on top of the external wrench step() wrote
        self._xfrc[:, self.body_id, 3:] += tau

    # ---------------------------------------------------------------- state
    @property
    def events(self) -> StepEvents:
        return self._events

    @property
    def time(self) -> np.ndarray:
        return self._time.copy()

    @property
    def base_pos(self) -> np.ndarray:
        return self._qpos[:, 0:3].copy()

    @property
    def base_quat(self) -> np.ndarray:
        """(N, 4) w, x, y, z: body frame to target frame."""
        return self._qpos[:, 3:7].copy()

    @property
    def base_rotation(self) -> np.ndarray:
        return quat_to_matrix(self._qpos[:, 3:7])

    @property
    def base_lin_vel(self) -> np.ndarray:
        """(N, 3) world frame (the free joint's linear velocity)."""
        return self._qvel[:, 0:3].copy()

    @property
    def base_ang_vel(self) -> np.ndarray:
        """(N, 3) world frame (MuJoCo stores the free joint's angular velocity in the body frame)."""
        return np.einsum("nij,nj->ni", self.base_rotation, self._qvel[:, 3:6])

    @property
    def joint_pos(self) -> np.ndarray:
        """(N, zeta*n) arm joints, arm-major."""
        return self._qpos[:, self.arm_qadr]

    @property
    def joint_vel(self) -> np.ndarray:
        return self._qvel[:, self.arm_vadr]

    @property
    def qpos(self) -> np.ndarray:
        return self._qpos.copy()

    @property
    def qvel(self) -> np.ndarray:
        return self._qvel.copy()

    @property
    def ee_pos(self) -> np.ndarray:
        """(N, zeta, 3) docking-face positions in the target frame."""
        return self._sens[:, self._s_ee_pos]

    @property
    def ee_quat(self) -> np.ndarray:
        return self._sens[:, self._s_ee_quat]

    @property
    def dock_force(self) -> np.ndarray:
        """(N, zeta, 3) force between wrist and pad, pad frame: the dock hold plus pad contact."""
        return self._sens[:, self._s_dock_f]

    @property
    def thruster_forces(self) -> np.ndarray:
        """(N, 6) N: what each thruster applies over the current step (+x, -x, +y, -y, +z, -z)."""
        return self._ctrl[:, self.n_arm_dof:].copy()

    def dock_force_norm(self) -> np.ndarray:
        return np.linalg.norm(self.dock_force, axis=-1)

    @property
    def pad_contact(self) -> np.ndarray:
        return self._sens[:, self._s_pad_c] > 0

    @property
    def docked(self) -> np.ndarray:
        return self.docks.docked.copy()

    @property
    def com(self) -> np.ndarray:
        """(N, 3) whole-robot centre of mass."""
        return self._sens[:, self._s_com].copy()

    @property
    def com_vel(self) -> np.ndarray:
        """(N, 3) whole-robot centre-of-mass velocity (linear momentum / mass)."""
        return self._sens[:, self._s_com_vel].copy()

    def get_data(self, env: int = 0) -> mujoco.MjData:
        """One environment as an MjData (for rendering or MuJoCo functions)."""
        return self.batch.get_data(env)
