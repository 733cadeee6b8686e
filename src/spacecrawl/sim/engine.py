"""Batched full-dynamics simulation of N robots (MuJoCo's `mujoco.batch`, C threads).

One `step()` is one policy step (1/policy_hz s): it applies joint position targets (PD servos),
thrust commands (split into the six thrusters) and dock commands, advances the physics, and
updates the state and events a controller or reward reads. Nothing loops over environments in
Python.

The state lives in torch tensors on the backend's device: zero-copy views of `mujoco.batch`'s
arrays (CPU, float64) or of MuJoCo Warp's (`wp.to_torch`, float32, on the Warp device). The step
contract is written once, in torch, so the warp backend runs it on the GPU without a host round
trip. Two ways to read the state: the NumPy properties (`base_pos`, `ee_pos`, ...: float64
copies, what the evaluation tools use) and `tensors()` (a `SimTensors` of device tensors, what the
training environment uses); `step()` takes either NumPy arrays or tensors.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from typing import Callable

import mujoco
import numpy as np
import torch
from mujoco import batch as mjbatch

from spacecrawl.errors import SpacecrawlError
from spacecrawl.geometry import quat_to_matrix
from spacecrawl.robot.description import RobotDescription
from spacecrawl.robot.model_builder import build_model, nominal_qpos
from spacecrawl.sim import perturbations
from spacecrawl.sim.docking import DockState
from spacecrawl.sim.thrusters import split_thrust
from spacecrawl.surface import FlatSurface, Surface
from spacecrawl.geometry.tensors import quat_to_matrix as quat_to_matrix_t


@dataclass(frozen=True)
class SimModel:
    """How the physics is stepped, where it may differ from the robot config: the evaluation model
    is the robot config's own (the defaults); training may choose a cheaper one (a training
    config's [sim] table, chosen by measurement: see docs/decisions.md)."""

    integrator: str | None = None  # None: the robot config's (RK4)
    timestep: float | None = None  # s; None: the robot config's (5 ms). Must divide the policy period.
    contacts: str = "all"  # "all", "self", "surface" or "body" (robot/model_builder.py build_model)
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
    """What happened during the last step, per environment (NumPy arrays from `step`, tensors on
    the simulator's device from `step_tensors`)."""

    body_collision: np.ndarray  # (N,) bool: the body (box or an arm base fixed to it) touched the surface
    link_contacts: np.ndarray  # (N,) int: moving arm links (not EE pads, not arm bases) touching anything
    dock_engaged: np.ndarray  # (N, zeta) bool: a dock engaged this step
    dock_broken: np.ndarray  # (N, zeta) bool: a dock broke away this step (force over the limit)
    dock_released: np.ndarray  # (N, zeta) bool: a dock released on command this step

    def numpy(self) -> "StepEvents":
        return StepEvents(*(_np(getattr(self, f)) for f in self.__dataclass_fields__))


@dataclass
class SimTensors:
    """The state after the last step as tensors on the simulator's device (target frame O)."""

    time: torch.Tensor  # (N,) s
    base_pos: torch.Tensor  # (N, 3)
    base_quat: torch.Tensor  # (N, 4) w, x, y, z: body -> O
    base_lin_vel: torch.Tensor  # (N, 3)
    base_ang_vel: torch.Tensor  # (N, 3) in O
    joint_pos: torch.Tensor  # (N, zeta*n)
    joint_vel: torch.Tensor  # (N, zeta*n)
    ee_pos: torch.Tensor  # (N, zeta, 3)
    ee_quat: torch.Tensor  # (N, zeta, 4)
    dock_force_norm: torch.Tensor  # (N, zeta) N
    docked: torch.Tensor  # (N, zeta) bool
    joint_torque: torch.Tensor  # (N, zeta*n) N m, what the arm actuators applied (qfrc_actuator)


def _np(t) -> np.ndarray:
    """A NumPy copy of a tensor (float64 for floating point)."""
    if not torch.is_tensor(t):
        return np.array(t)
    a = t.detach().cpu().numpy()
    return a.astype(np.float64) if a.dtype.kind == "f" else a.copy()


class BatchSim:
    """N robots of one description on one surface, stepped together on `n_threads` threads."""

    def __init__(self, desc: RobotDescription, surface: Surface | None = None, n_envs: int = 1,
                 n_threads: int = 2, orbit: bool | None = None, model: SimModel | None = None,
                 model_edit: Callable[[mujoco.MjModel], None] | None = None, backend: str = "mujoco",
                 device: str = "cpu"):
        """model: how to step the physics (default: the robot config's, the evaluation model).
        model_edit: changes the built MjModel before the batch is made (a fault, e.g. a weak arm).
        backend: "mujoco" (MuJoCo's C library, mujoco.batch, on the CPU) or "warp" (MuJoCo Warp on
        `device`, "cpu" or "cuda:0", sim/warp_batch.py; the same model and step contract)."""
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
            self.device, self.dtype = torch.device("cpu"), torch.float64
        elif backend == "warp":
            from spacecrawl.sim.warp_batch import WarpBatch
            self.batch = WarpBatch(self.model, n_envs, device)
            self.device, self.dtype = self.batch.torch_device, torch.float32
        else:
            raise SpacecrawlError(f"unknown simulator backend '{backend}' (mujoco or warp)")
        self.backend = backend
        m = self.model
        self.zeta, self.nj = desc.n_arms, desc.n_joints
        self.n_arm_dof = self.zeta * self.nj
        self.substeps = desc.substeps
        self.dt = self.substeps * m.opt.timestep
        self.thrust_max = np.array(desc.thrust_max)
        f = dict(dtype=self.dtype, device=self.device)
        # what the thrusters deliver: scale * commanded + bias, clipped to [0, limit] (faults set them)
        self.thruster_scale = torch.ones((n_envs, 6), **f)
        self.thruster_bias = torch.zeros((n_envs, 6), **f)  # N
        self.external_wrench = torch.zeros((n_envs, 6), **f)  # N, N m on the body in the target frame, held over a step
        # the body's mass (and inertia) factor per world, 1 = the robot config's (`scale_mass`)
        self.body_mass_scale = torch.ones(n_envs, **f)
        self._body_mass = self._body_inertia = None

        self._qpos, self._qvel, self._ctrl = self.field("qpos"), self.field("qvel"), self.field("ctrl")
        self._eq_active, self._mocap_pos, self._mocap_quat = (self.field("eq_active"), self.field("mocap_pos"),
                                                              self.field("mocap_quat"))
        self._xfrc = self.field("xfrc_applied")
        self._qfrc = self.field("qfrc_applied")
        self._time = self.field("time")
        self._sens = self.field("sensordata")
        self._qfrc_act = self.field("qfrc_actuator")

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
        # the index arrays as tensors on the device, for the step's gathers and scatters
        i = lambda a: torch.as_tensor(a, dtype=torch.long, device=self.device)  # noqa: E731
        self._iq, self._iv, self._ieq, self._imocap = i(self.arm_qadr), i(self.arm_vadr), i(self.eq_ids), i(self.mocap_ids)
        self._i_ee_pos, self._i_ee_quat, self._i_dock_f = i(self._s_ee_pos), i(self._s_ee_quat), i(self._s_dock_f)
        self._i_body_c, self._i_link_c, self._i_pad_c = i(self._s_body_c), i(self._s_link_c), i(self._s_pad_c)
        self._torque_limit = torch.as_tensor(self.torque_limit, **f)
        self._thrust_max = torch.as_tensor(self.thrust_max, **f)
        self._all = torch.arange(n_envs, device=self.device)

        self.docks = DockState(n_envs, self.zeta, desc.capture_distance, desc.break_force, self.device, self.dtype)
        self.orbit = desc.orbit_enabled if orbit is None else orbit
        self._n_orbit = perturbations.mean_motion(desc.orbit_altitude_km)
        self._inertia_body = None  # filled lazily from the centroidal model when the orbit is on
        self.q_nominal = nominal_qpos(m, desc)
        self.reset()

    # ---------------------------------------------------------------- fields
    def field(self, name: str) -> torch.Tensor:
        """A data field of every world, (N, ...), as a tensor that shares the backend's memory."""
        if self.backend == "warp":
            return self.batch.bind(name)
        with warnings.catch_warnings():  # outputs (sensordata, qfrc_actuator) are read-only views: only read
            warnings.simplefilter("ignore", UserWarning)
            return torch.from_numpy(self.batch.bind(name))

    def model_field(self, name: str) -> torch.Tensor:
        """A model field made per-world (e.g. body_mass for mass randomization), (N, ...) on the
        device; after writing it, `set_const(ids)` recomputes the constants derived from it."""
        if self.backend == "warp":
            return self.batch.expand(name)
        return torch.from_numpy(self.batch.expand(name))

    def set_const(self, ids=None) -> None:
        self.batch.set_const(None if ids is None else np.asarray(ids))

    def scale_mass(self, scale, ids=None) -> None:
        """The system mass of worlds `ids` (all if None) times `scale` (a float or one per world).
        The change goes to the body (it is the fuel that varies, paper §5.1), its inertia alike (a
        uniform box), as a robot config with that total mass builds it; the constants derived from
        them are recomputed. `self.model`, which the controllers copy for their model terms, keeps
        the nominal mass: a controller is not told the change."""
        ids_t, b = self._ids(ids), self.body_id
        if self._body_mass is None:  # made per-world on first use: an unscaled run steps the shared model
            if np.all(np.asarray(scale) == 1.0):
                return
            self._body_mass, self._body_inertia = self.model_field("body_mass"), self.model_field("body_inertia")
        m0 = float(self.model.body_mass[b])
        self.body_mass_scale[ids_t] = 1.0 + (self._t(scale) - 1.0) * self.desc.total_mass / m0
        body = self.body_mass_scale[ids_t]
        self._body_mass[ids_t, b] = (m0 * body).to(self._body_mass.dtype)
        self._body_inertia[ids_t, b] = (self._t(self.model.body_inertia[b]) * body[:, None]).to(self._body_inertia.dtype)
        self.set_const(None if ids is None else ids_t.cpu().numpy())

    def _t(self, x, dtype: torch.dtype | None = None) -> torch.Tensor:
        return torch.as_tensor(x, dtype=dtype or self.dtype, device=self.device)

    def _ids(self, ids) -> torch.Tensor:
        return self._all if ids is None else torch.as_tensor(ids, dtype=torch.long, device=self.device)

    # ---------------------------------------------------------------- reset
    def reset(self, ids=None, qpos=None, qvel=None, docked=None) -> None:
        """Reset environments `ids` (all if None) to qpos (default: nominal stance), qvel (default 0).

        docked: (len(ids), zeta) bool, docks to engage at the reset pose, whatever the capture
            distance (a start already docked; default: none).
        """
        ids = self._ids(ids)
        self._qpos[ids] = self._t(self.q_nominal if qpos is None else qpos)
        self._qvel[ids] = 0.0 if qvel is None else self._t(qvel)
        self._ctrl[ids] = 0.0
        self._ctrl[ids, : self.n_arm_dof] = self._qpos[ids][:, self._iq]
        self._eq_active[ids] = False
        self._xfrc[ids] = 0.0
        self._qfrc[ids] = 0.0
        self._time[ids] = 0.0
        self.docks.reset(ids)
        self.batch.forward(ids.cpu().numpy(), stage=mujoco.mjtStage.mjSTAGE_ACC.value)
        if docked is not None:
            self._engage(self._t(docked, torch.bool), ids=ids, force=True)
            self._sync_docks()
        zn = lambda *shape, dtype=torch.bool: torch.zeros(shape, dtype=dtype, device=self.device)  # noqa: E731
        self._events_t = StepEvents(zn(self.n), zn(self.n, dtype=torch.long), zn(self.n, self.zeta),
                                    zn(self.n, self.zeta), zn(self.n, self.zeta))
        self._events = None

    # ---------------------------------------------------------------- step
    def step(self, joint_targets, thrust_cmd, dock_cmd=None, joint_torque=None) -> StepEvents:
        """Advance one policy step; NumPy events (see `step_tensors` for the arguments)."""
        self._events = self.step_tensors(joint_targets, thrust_cmd, dock_cmd, joint_torque).numpy()
        return self._events

    def step_tensors(self, joint_targets, thrust_cmd, dock_cmd=None, joint_torque=None) -> StepEvents:
        """Advance one policy step; events as tensors on the device. Arguments: NumPy arrays or tensors.

        joint_targets: (N, zeta*n) rad, PD position targets (clipped to the joint ranges).
        thrust_cmd: (N, 3) N, signed force per body axis (split into the six, clipped to limits).
        dock_cmd: (N, zeta) bool, True = this EE should be docked. None keeps the docks as they are.
        joint_torque: (N, zeta*n) N m, feed-forward torque added to the PD servos (impedance control);
            held over the step. None: zero.
        """
        self._events = None
        lim = self._torque_limit
        self._qfrc[:, self._iv] = 0.0 if joint_torque is None else torch.clamp(self._t(joint_torque), -lim, lim)
        ctrl = self._ctrl
        ctrl[:, : self.n_arm_dof] = self._t(joint_targets)
        six = split_thrust(self._t(thrust_cmd), self._thrust_max) * self.thruster_scale + self.thruster_bias
        ctrl[:, self.n_arm_dof:] = torch.clamp(six, torch.zeros_like(self._thrust_max), self._thrust_max)
        engaged = released = torch.zeros((self.n, self.zeta), dtype=torch.bool, device=self.device)
        if dock_cmd is not None:
            dock_cmd = self._t(dock_cmd, torch.bool)
            released = self.docks.command(dock_cmd)
            # on the CPU, skip the capture test when no free dock is wanted (most steps); on a GPU
            # asking would wait for the device, so the masked capture always runs there
            if self.device.type != "cpu" or bool((dock_cmd & ~self.docks.docked).any()):
                engaged = self._engage(dock_cmd)
        self._sync_docks()
        self._xfrc[:, self.body_id] = self.external_wrench
        if self.orbit:
            self._apply_orbit()
        # VEL stage: positions, velocities and their sensors are current after the step; force
        # sensors (dock hold) report the last substep's constraint forces, i.e. what just acted.
        self.batch.step(nstep=self.substeps, stage=mujoco.mjtStage.mjSTAGE_VEL.value)
        broken = self.docks.check_break(self._dock_force_norm())
        self._sync_docks()
        s = self._sens
        self._events_t = StepEvents(
            body_collision=(s[:, self._i_body_c] > 0).any(dim=1),
            link_contacts=(s[:, self._i_link_c] > 0).sum(dim=1),
            dock_engaged=engaged, dock_broken=broken, dock_released=released)
        return self._events_t

    def _engage(self, want: torch.Tensor, ids: torch.Tensor | None = None, force: bool = False) -> torch.Tensor:
        """Engage docks that are wanted, free, and (unless force) within capture distance of the surface,
        with the pad over the surface patch (beyond a plate's edge there is nothing to dock to).
        Masked writes, no per-dock indexing: nothing here waits for the device."""
        ids = self._all if ids is None else ids
        # float64 whatever the backend: the anchor is where the weld holds the pad for a whole stance
        ee = self._sens[ids][:, self._i_ee_pos].double()
        quat = self._sens[ids][:, self._i_ee_quat].double()
        x, y = ee[..., 0], ee[..., 1]
        gap = ee[..., 2] - self.surface.height_torch(x, y)
        gap = torch.where(self.surface.contains(x, y), gap, torch.inf)
        new = self.docks.engage(ids, want, gap, force)
        zaxis = quat_to_matrix_t(quat)[..., :, 2]
        rows, cols = ids[:, None], self._imocap[None, :]
        pos_dtype = self._mocap_pos.dtype
        self._mocap_pos[rows, cols] = torch.where(new[..., None], (ee - self.pad_offset * zaxis).to(pos_dtype),
                                                  self._mocap_pos[rows, cols])
        self._mocap_quat[rows, cols] = torch.where(new[..., None], quat.to(pos_dtype), self._mocap_quat[rows, cols])
        full = torch.zeros((self.n, self.zeta), dtype=torch.bool, device=self.device)
        full[ids] = new
        return full

    def _sync_docks(self) -> None:
        """The welds of the docks that hold (eq_active is float64 in MuJoCo's batch, bool in Warp's)."""
        self._eq_active[:, self._ieq] = self.docks.docked.to(self._eq_active.dtype)

    def _apply_orbit(self) -> None:
        """Orbital perturbations (NumPy, on the host: an evaluation feature, off in training)."""
        if self._inertia_body is None:
            from spacecrawl.robot.centroidal import centroidal_model
            self._inertia_body = centroidal_model(self.desc).inertia
        b = self.body_id  # each world's system mass (`scale_mass` changes its body's)
        mass = float(self.model.body_mass.sum()) + float(self.model.body_mass[b]) * (
            self.body_mass_scale.cpu().numpy()[:, None] - 1.0)
        f = perturbations.cw_force(mass, self.base_pos, self.base_lin_vel, self._n_orbit)
        tau = perturbations.gravity_gradient_torque(self._inertia_body, self.base_rotation, self._n_orbit)
        self._xfrc[:, self.body_id, :3] += self._t(f)  # on top of the external wrench step() wrote
        self._xfrc[:, self.body_id, 3:] += self._t(tau)

    def _dock_force_norm(self) -> torch.Tensor:
        return torch.linalg.norm(self._sens[:, self._i_dock_f], dim=-1)

    # ---------------------------------------------------------------- state as tensors
    def tensors(self) -> SimTensors:
        """The state as tensors on the device (read once per step by the training environment)."""
        q, v, s = self._qpos, self._qvel, self._sens
        quat = q[:, 3:7]
        ang = (quat_to_matrix_t(quat) @ v[:, 3:6, None])[..., 0]  # MuJoCo's free joint: body frame -> O
        return SimTensors(time=self._time.clone(), base_pos=q[:, 0:3].clone(), base_quat=quat.clone(),
                          base_lin_vel=v[:, 0:3].clone(), base_ang_vel=ang, joint_pos=q[:, self._iq],
                          joint_vel=v[:, self._iv], ee_pos=s[:, self._i_ee_pos], ee_quat=s[:, self._i_ee_quat],
                          dock_force_norm=self._dock_force_norm(), docked=self.docks.docked.clone(),
                          joint_torque=self._qfrc_act[:, self._iv])

    # ---------------------------------------------------------------- state as NumPy
    @property
    def events(self) -> StepEvents:
        if self._events is None:
            self._events = self._events_t.numpy()
        return self._events

    @property
    def events_tensors(self) -> StepEvents:
        return self._events_t

    @property
    def time(self) -> np.ndarray:
        return _np(self._time)

    @property
    def base_pos(self) -> np.ndarray:
        return _np(self._qpos[:, 0:3])

    @property
    def base_quat(self) -> np.ndarray:
        """(N, 4) w, x, y, z: body frame to target frame."""
        return _np(self._qpos[:, 3:7])

    @property
    def base_rotation(self) -> np.ndarray:
        return quat_to_matrix(self.base_quat)

    @property
    def base_lin_vel(self) -> np.ndarray:
        """(N, 3) world frame (the free joint's linear velocity)."""
        return _np(self._qvel[:, 0:3])

    @property
    def base_ang_vel(self) -> np.ndarray:
        """(N, 3) world frame (MuJoCo stores the free joint's angular velocity in the body frame)."""
        return np.einsum("nij,nj->ni", self.base_rotation, _np(self._qvel[:, 3:6]))

    @property
    def joint_pos(self) -> np.ndarray:
        """(N, zeta*n) arm joints, arm-major."""
        return _np(self._qpos[:, self._iq])

    @property
    def joint_vel(self) -> np.ndarray:
        return _np(self._qvel[:, self._iv])

    @property
    def joint_torque(self) -> np.ndarray:
        """(N, zeta*n) N m: what the arm actuators applied in the last substep."""
        return _np(self._qfrc_act[:, self._iv])

    @property
    def qpos(self) -> np.ndarray:
        return _np(self._qpos)

    @property
    def qvel(self) -> np.ndarray:
        return _np(self._qvel)

    @property
    def ee_pos(self) -> np.ndarray:
        """(N, zeta, 3) docking-face positions in the target frame."""
        return _np(self._sens[:, self._i_ee_pos])

    @property
    def ee_quat(self) -> np.ndarray:
        return _np(self._sens[:, self._i_ee_quat])

    @property
    def dock_force(self) -> np.ndarray:
        """(N, zeta, 3) force between wrist and pad, pad frame: the dock hold plus pad contact."""
        return _np(self._sens[:, self._i_dock_f])

    @property
    def thruster_forces(self) -> np.ndarray:
        """(N, 6) N: what each thruster applies over the current step (+x, -x, +y, -y, +z, -z)."""
        return _np(self._ctrl[:, self.n_arm_dof:])

    def dock_force_norm(self) -> np.ndarray:
        return _np(self._dock_force_norm())

    @property
    def pad_contact(self) -> np.ndarray:
        return _np(self._sens[:, self._i_pad_c] > 0)

    @property
    def docked(self) -> np.ndarray:
        return _np(self.docks.docked)

    @property
    def com(self) -> np.ndarray:
        """(N, 3) whole-robot centre of mass."""
        return _np(self._sens[:, self._s_com])

    @property
    def com_vel(self) -> np.ndarray:
        """(N, 3) whole-robot centre-of-mass velocity (linear momentum / mass)."""
        return _np(self._sens[:, self._s_com_vel])

    def get_data(self, env: int = 0) -> mujoco.MjData:
        """One environment as an MjData (for rendering or MuJoCo functions)."""
        return self.batch.get_data(env)
