"""The robot's and the surface's geometry as triangle meshes, for a browser to draw.

The robot's shapes are the MuJoCo model's own geoms (boxes, capsules, cylinders, spheres,
ellipsoids, meshes), each placed in its body's frame, so the viewer shows exactly what the
simulator collides; the body frames' poses over time come from MuJoCo's forward kinematics. The
surface is sampled from the same height function the planner and the simulator use.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spacecrawl.surface import Surface

SURFACE_STEP_M = 0.04  # grid spacing of the surface mesh: curvature visible, ~40k triangles at 8 m x 8 m


@dataclass(frozen=True)
class GeomMesh:
    body: int  # MuJoCo body id whose frame it is placed in
    vertices: np.ndarray  # (V, 3) body frame
    faces: np.ndarray  # (T, 3) int
    rgba: np.ndarray  # (4,) 0..1


def robot_meshes(model, group: int | None = None) -> list[GeomMesh]:
    """Every geom of the robot (not attached to the world body) as a mesh in its body's frame;
    group: only that geom group."""
    import mujoco
    import trimesh

    T = mujoco.mjtGeom
    out = []
    for g in range(model.ngeom):
        body = int(model.geom_bodyid[g])
        if body == 0 or (group is not None and int(model.geom_group[g]) != group):
            continue
        kind, size = int(model.geom_type[g]), model.geom_size[g]
        if kind == T.mjGEOM_BOX:
            m = trimesh.creation.box(extents=2 * size)
        elif kind == T.mjGEOM_SPHERE:
            m = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
        elif kind == T.mjGEOM_ELLIPSOID:
            m = trimesh.creation.icosphere(subdivisions=2, radius=1.0)
            m.apply_scale(size[:3])
        elif kind == T.mjGEOM_CAPSULE:
            m = trimesh.creation.capsule(height=2 * size[1], radius=size[0], count=[16, 8])
        elif kind == T.mjGEOM_CYLINDER:
            m = trimesh.creation.cylinder(radius=size[0], height=2 * size[1], sections=20)
        elif kind == T.mjGEOM_MESH:
            i = int(model.geom_dataid[g])
            v0, nv = model.mesh_vertadr[i], model.mesh_vertnum[i]
            f0, nf = model.mesh_faceadr[i], model.mesh_facenum[i]
            m = trimesh.Trimesh(model.mesh_vert[v0:v0 + nv].copy(), model.mesh_face[f0:f0 + nf].copy(), process=False)
        else:  # planes, height fields and lines are not part of a robot
            continue
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, model.geom_quat[g])
        v = np.asarray(m.vertices) @ R.reshape(3, 3).T + model.geom_pos[g]
        out.append(GeomMesh(body, v.astype(np.float32), np.asarray(m.faces, np.int32), model.geom_rgba[g].copy()))
    return out


def surface_mesh(surface: Surface, step: float = SURFACE_STEP_M) -> tuple[np.ndarray, np.ndarray]:
    """(V, 3) vertices and (T, 3) faces of the surface over its extent, a grid of `step` spacing."""
    (rx, ry), (cx, cy) = surface.extent, surface.center
    if surface.is_flat():  # two triangles draw a plate
        step = 2 * max(rx, ry)
    xs = np.linspace(cx - rx, cx + rx, max(2, int(round(2 * rx / step)) + 1))
    ys = np.linspace(cy - ry, cy + ry, max(2, int(round(2 * ry / step)) + 1))
    X, Y = np.meshgrid(xs, ys)
    V = np.column_stack([X.ravel(), Y.ravel(), np.asarray(surface.height(X, Y), float).ravel()])
    nx = len(xs)
    i = (np.arange(len(ys) - 1)[:, None] * nx + np.arange(nx - 1)[None]).ravel()  # each cell's lower-left corner
    faces = np.concatenate([np.column_stack([i, i + 1, i + nx + 1]), np.column_stack([i, i + nx + 1, i + nx])])
    return V.astype(np.float32), faces.astype(np.int32)


def body_poses(model, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World positions (F, nbody, 3) and orientations (F, nbody, 4; w, x, y, z) of every body at
    each frame's qpos (MuJoCo's forward kinematics)."""
    import mujoco

    data = mujoco.MjData(model)
    pos = np.empty((len(qpos), model.nbody, 3))
    quat = np.empty((len(qpos), model.nbody, 4))
    for f, q in enumerate(qpos):  # a one-off precomputation per recording, not a control path
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos[f], quat[f] = data.xpos, data.xquat
    return pos, quat
