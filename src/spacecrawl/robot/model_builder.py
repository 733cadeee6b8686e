"""Build the MuJoCo model of a robot description and a surface with MuJoCo's model-editing API (MjSpec).

Naming (used by the simulator, controllers and tests):
  body 'body' (free joint 'root', site 'thrust_site' at its CoM), arm bodies '<ARM>_<link>',
  hinge joints '<ARM>_<joint>', EE pad body '<ARM>_pad' with site '<ARM>_ee' on its docking face,
  mocap body '<ARM>_dock' and weld equality '<ARM>_dock' (inactive until docked),
  actuators '<ARM>_<joint>' (PD position servos) then 'thrust+x' ... 'thrust-z'.
Sensors, in this order: per arm 'ee_pos_<ARM>' (3), 'ee_quat_<ARM>' (4), 'dock_force_<ARM>' (3);
  'com' (3), 'com_vel' (3) of the whole robot; per body geom (box, arm bases) 'surface_contact_<geom>' (1: contacts with the surface); per arm 'pad_contact_<ARM>' (1);
  per arm and link 'link_contact_<ARM>_<link>' (1).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from spacecrawl.robot.description import THRUSTER_NAMES, RobotDescription
from spacecrawl.surface import FlatSurface, Surface

ROBOT_GEOM_GROUP = 1  # the surface is group 0: rays and renders can select either
ROBOT_GROUP_RGBA = [0.85, 0.75, 0.35, 1.0]
BODY_RGBA = [0.8, 0.8, 0.85, 1.0]
PAD_RGBA = [0.2, 0.5, 0.9, 1.0]


def _quat_z_to(d: np.ndarray) -> list[float]:
    """Quaternion (w, x, y, z) rotating +z onto unit vector d."""
    z = np.array([0.0, 0.0, 1.0])
    c = float(np.dot(z, d))
    if c > 1 - 1e-12:
        return [1.0, 0.0, 0.0, 0.0]
    if c < -1 + 1e-12:
        return [0.0, 1.0, 0.0, 0.0]
    axis = np.cross(z, d)
    axis /= np.linalg.norm(axis)
    half = 0.5 * math.acos(c)
    return [math.cos(half), *(math.sin(half) * axis)]


def mount_quat(mount) -> np.ndarray:
    """Arm base orientation in the body frame: yaw about body z, then roll about the arm's x."""
    yaw, roll = math.radians(mount.yaw_deg), math.radians(mount.roll_deg)
    qz = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    qx = np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, qz, qx)
    return out


def _box_inertia(m: float, half: tuple[float, float, float]) -> list[float]:
    a, b, c = (2 * h for h in half)
    return [m / 12 * (b * b + c * c), m / 12 * (a * a + c * c), m / 12 * (a * a + b * b)]


def build_spec(desc: RobotDescription, surface: Surface | None = None) -> mujoco.MjSpec:
    surface = surface or FlatSurface()
    spec = mujoco.MjSpec()
    spec.modelname = desc.name
    spec.compiler.degree = False  # every angle in the config is in radians
    spec.option.gravity = [0.0, 0.0, 0.0]  # free flight in orbit; orbital terms are applied as forces
    spec.option.timestep = desc.timestep
    spec.option.integrator = getattr(mujoco.mjtIntegrator, f"mjINT_{desc.integrator.upper()}")
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 1280, 960
    spec.stat.extent, spec.stat.center = 2.5, [0.0, 0.0, 0.3]

    surface.add_to_spec(spec)
    spec.worldbody.add_light(pos=[0, 0, 4], dir=[0, 0, -1], diffuse=[0.8, 0.8, 0.8])

    body = spec.worldbody.add_body(name="body", pos=[0, 0, float(surface.height(0, 0)) + desc.initial_height])
    body.add_freejoint(name="root")
    body.mass = desc.body_mass
    body.inertia = _box_inertia(desc.body_mass, desc.body_half_size)
    body.ipos, body.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
    body.explicitinertial = True
    body.add_geom(name="body", type=mujoco.mjtGeom.mjGEOM_BOX, size=list(desc.body_half_size), rgba=BODY_RGBA,
                  mass=0.0, group=ROBOT_GEOM_GROUP)
    body.add_site(name="thrust_site", size=[0.02, 0.02, 0.02])

    for mount in desc.mounts:
        _add_arm(spec, body, desc, mount)

    for th_name, fmax, axis in zip(THRUSTER_NAMES, desc.thrust_max, range(6)):
        gear = [0.0] * 6
        gear[axis // 2] = 1.0 if axis % 2 == 0 else -1.0
        spec.add_actuator(name=f"thrust{th_name}", trntype=mujoco.mjtTrn.mjTRN_SITE, target="thrust_site",
                          gear=gear, ctrllimited=True, ctrlrange=[0.0, fmax])
    _add_sensors(spec, desc)
    return spec


def _add_arm(spec: mujoco.MjSpec, body, desc: RobotDescription, mount) -> None:
    arm = mount.name
    parent = body.add_body(name=f"{arm}_{desc.links[0].name}", pos=list(mount.position),
                           quat=mount_quat(mount).tolist())
    first = True
    offset = np.zeros(3)
    for link in desc.links:
        if not first:
            parent = parent.add_body(name=f"{arm}_{link.name}", pos=offset.tolist())
        first = False
        d = np.array(link.direction)
        end = link.length * d
        parent.mass = link.mass
        parent.ipos = (0.5 * end).tolist()
        parent.iquat = _quat_z_to(d)
        parent.inertia = list(link.inertia)
        parent.explicitinertial = True
        if link.joint is not None:
            j = link.joint
            parent.add_joint(name=f"{arm}_{j.name}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(j.axis),
                             range=list(j.range), limited=True, armature=desc.armature)
            spec.add_actuator(name=f"{arm}_{j.name}", target=f"{arm}_{j.name}", trntype=mujoco.mjtTrn.mjTRN_JOINT,
                              gaintype=mujoco.mjtGain.mjGAIN_FIXED, biastype=mujoco.mjtBias.mjBIAS_AFFINE,
                              gainprm=[desc.kp] + [0.0] * 9, biasprm=[0.0, -desc.kp, -desc.kd] + [0.0] * 7,
                              ctrllimited=True, ctrlrange=list(j.range), forcelimited=True,
                              forcerange=[-j.torque_limit, j.torque_limit])
        parent.add_geom(name=f"{arm}_{link.name}", type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[desc.link_radius, 0, 0],
                        fromto=[0, 0, 0, *end], rgba=ROBOT_GROUP_RGBA, mass=0.0,
                        group=ROBOT_GEOM_GROUP)
        offset = end
    # Links two apart sit side by side at a joint in a real arm (the UR5's lateral offsets); this
    # capsule model has no offsets, so those pairs would touch at bent joints. MuJoCo already
    # excludes parent-child pairs; exclude grandparent-grandchild ones too.
    names = [f"{arm}_{link.name}" for link in desc.links] + [f"{arm}_pad"]
    for a, b in zip(names, names[2:]):
        spec.add_exclude(bodyname1=a, bodyname2=b)
    tool = np.array(desc.links[-1].direction)
    pad = parent.add_body(name=f"{arm}_pad", pos=offset.tolist(), quat=_quat_z_to(tool))
    if desc.pad_mass > 0:
        pad.mass = desc.pad_mass
        pad.inertia = [1e-4, 1e-4, 1e-4]
        pad.ipos, pad.iquat = [0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]
        pad.explicitinertial = True
    pad.add_geom(name=f"{arm}_pad", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                 size=[desc.pad_radius, 0.5 * desc.pad_length, 0], pos=[0, 0, 0.5 * desc.pad_length],
                 rgba=PAD_RGBA, mass=0.0, group=ROBOT_GEOM_GROUP)
    pad.add_site(name=f"{arm}_pad_root", size=[0.01, 0.01, 0.01])
    # The docking face: z axis of this site points out of the pad, onto the surface.
    pad.add_site(name=f"{arm}_ee", pos=[0, 0, desc.pad_length], size=[0.015, 0.015, 0.015])

    dock = spec.worldbody.add_body(name=f"{arm}_dock", mocap=True)
    dock.add_site(name=f"{arm}_dock", size=[0.01, 0.01, 0.01], rgba=[1, 0, 0, 0.5])
    eq = spec.add_equality(name=f"{arm}_dock", type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                           name1=f"{arm}_pad", name2=f"{arm}_dock", active=False)
    # anchor 0, relpose identity (pad frame == dock frame), torquescale 1: a rigid hold in all 6 directions
    eq.data = [0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 1, 0]


def _add_sensors(spec: mujoco.MjSpec, desc: RobotDescription) -> None:
    S = mujoco.mjtSensor
    for arm in desc.arm_names:
        spec.add_sensor(name=f"ee_pos_{arm}", type=S.mjSENS_FRAMEPOS, objtype=mujoco.mjtObj.mjOBJ_SITE,
                        objname=f"{arm}_ee")
        spec.add_sensor(name=f"ee_quat_{arm}", type=S.mjSENS_FRAMEQUAT, objtype=mujoco.mjtObj.mjOBJ_SITE,
                        objname=f"{arm}_ee")
        # Force between wrist and pad, in the pad frame: with a massless pad this is the dock's hold
        # force plus any pad contact, i.e. what the surface exerts on the robot through this EE.
        spec.add_sensor(name=f"dock_force_{arm}", type=S.mjSENS_FORCE, objtype=mujoco.mjtObj.mjOBJ_SITE,
                        objname=f"{arm}_pad_root")
    # whole-robot centre of mass and its velocity (momentum / mass), for tests and rewards
    spec.add_sensor(name="com", type=S.mjSENS_SUBTREECOM, objtype=mujoco.mjtObj.mjOBJ_BODY, objname="body")
    spec.add_sensor(name="com_vel", type=S.mjSENS_SUBTREELINVEL, objtype=mujoco.mjtObj.mjOBJ_BODY, objname="body")
    # contact sensors: intprm = [data spec (1 = found: number of contacts), reduce (0), one slot]
    # the body (box and the arm bases fixed to it) against the surface: the collision event
    for geom in ["body"] + [f"{a}_{link.name}" for a in desc.arm_names for link in desc.links if link.joint is None]:
        spec.add_sensor(name=f"surface_contact_{geom}", type=S.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_GEOM,
                        objname=geom, reftype=mujoco.mjtObj.mjOBJ_GEOM, refname="surface", intprm=[1, 0, 1])
    for arm in desc.arm_names:
        spec.add_sensor(name=f"pad_contact_{arm}", type=S.mjSENS_CONTACT, objtype=mujoco.mjtObj.mjOBJ_GEOM,
                        objname=f"{arm}_pad", intprm=[1, 0, 1])
    for arm in desc.arm_names:
        for link in desc.links:
            spec.add_sensor(name=f"link_contact_{arm}_{link.name}", type=S.mjSENS_CONTACT,
                            objtype=mujoco.mjtObj.mjOBJ_GEOM, objname=f"{arm}_{link.name}", intprm=[1, 0, 1])


CONTACTS = ("all", "self", "surface", "body")


def build_model(desc: RobotDescription, surface: Surface | None = None, contacts: str = "all",
                plane: bool = False) -> mujoco.MjModel:
    """The compiled model. contacts, for cheaper training models:
    - "all": every geom pair (the evaluation model);
    - "self": every pair but one arm against another: the surface against the robot, the arm links
      against the body, the arm bases and their own arm's other links. A folded arm jams against
      its own base or the body in the evaluation model; without these pairs it passes through and
      the body tracks as if nothing were there;
    - "surface": robot geoms collide with the surface only, not with each other (the body-collision,
      pad and link-contact sensors keep working, except for link-link touches);
    - "body": only the body box and the arm bases fixed to it collide, with the surface: the
      body-collision event stays, pads and links pass through (the docks' capture and hold are
      not contacts, so docking is unchanged; a pad pressed onto the surface is not pushed back).
    plane: a flat plate collides as the plane of its top face instead of as a box (MuJoCo's
    analytic plane-capsule and plane-cylinder tests instead of box-capsule and convex box-cylinder
    ones; the same face, without the plate's edges and underside)."""
    spec = build_spec(desc, surface)
    if plane:
        if not (surface or FlatSurface()).is_flat():
            raise ValueError("plane = true needs a flat surface (a height field has no plane)")
        g = spec.geom("surface")
        g.pos = [g.pos[0], g.pos[1], g.pos[2] + g.size[2]]  # the box's top face
        g.type = mujoco.mjtGeom.mjGEOM_PLANE
    model = spec.compile()
    if contacts not in CONTACTS:
        raise ValueError(f"contacts must be one of {CONTACTS}, got {contacts!r}")
    if contacts != "all":
        # collide iff (contype_a & conaffinity_b) or (contype_b & conaffinity_a): robot 2/1, surface 1/2
        surface_id = model.geom("surface").id
        robot = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
        model.geom_contype[robot], model.geom_conaffinity[robot] = 2, 1
        model.geom_contype[surface_id], model.geom_conaffinity[surface_id] = 1, 2
        body_id = model.body("body").id
        fixed = (model.geom_bodyid == body_id) | ((model.body_jntnum[model.geom_bodyid] == 0)
                                                   & (model.body_parentid[model.geom_bodyid] == body_id))
        moving = robot & ~fixed
        moving[surface_id] = False
    if contacts == "self":  # bit 4: fixed -> moving, bit 8: moving -> fixed, bit 16 << arm: within an arm
        model.geom_contype[robot & fixed] |= 4
        model.geom_conaffinity[robot & fixed] |= 8
        arm = _arm_of_geoms(model, body_id)
        for a in np.unique(arm[moving]):
            own = moving & (arm == a)
            model.geom_contype[own] |= 8 | (16 << int(a))
            model.geom_conaffinity[own] |= 4 | (16 << int(a))
    if contacts == "body":
        model.geom_contype[moving], model.geom_conaffinity[moving] = 0, 0
    return model


def _arm_of_geoms(model: mujoco.MjModel, body_id: int) -> np.ndarray:
    """(ngeom,) index of the body's child subtree each geom belongs to (-1: the body, the world)."""
    roots = [b for b in range(model.nbody) if model.body_parentid[b] == body_id and b != body_id]
    out = np.full(model.ngeom, -1)
    for g in range(model.ngeom):
        b = int(model.geom_bodyid[g])
        while b not in (0, body_id) and model.body_parentid[b] != body_id:
            b = int(model.body_parentid[b])
        if b in roots:
            out[g] = roots.index(b)
    if len(roots) > 27:  # 16 << arm must stay within MuJoCo's 32 contype bits
        raise ValueError(f"contacts = 'self' supports at most 27 arms (the model has {len(roots)})")
    return out


def nominal_qpos(model: mujoco.MjModel, desc: RobotDescription) -> np.ndarray:
    """qpos with every arm at its nominal joints and the body at its initial pose."""
    q = model.qpos0.copy()
    for arm in desc.arm_names:
        for j, val in zip(desc.joints, desc.nominal_joints):
            q[model.jnt_qposadr[model.joint(f"{arm}_{j.name}").id]] = val
    return q
