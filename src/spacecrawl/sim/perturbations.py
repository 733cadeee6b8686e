"""Optional orbital perturbations about a circular target orbit (off by default).

The target frame O is taken as the Hill (LVLH) frame of the target: z radial (away from
Earth), x along-track, y cross-track (completing a right-handed frame, y = z x x).
Relative motion (Clohessy-Wiltshire) and gravity-gradient torque, applied to the body as
external wrenches held over a policy step (they change on orbital time scales, ~90 min).
"""

from __future__ import annotations

import numpy as np

MU_EARTH = 3.986004418e14  # m^3/s^2
R_EARTH = 6378.137e3  # m


def mean_motion(altitude_km: float) -> float:
    r = R_EARTH + 1e3 * altitude_km
    return float(np.sqrt(MU_EARTH / r**3))


def cw_force(mass: float | np.ndarray, pos: np.ndarray, vel: np.ndarray, n: float) -> np.ndarray:
    """Clohessy-Wiltshire apparent force (N) on a point mass (a float, or (..., 1)) at pos/vel (..., 3) in O."""
    y, z = pos[..., 1], pos[..., 2]
    vx, vz = vel[..., 0], vel[..., 2]
    ax = -2.0 * n * vz  # along-track
    ay = -(n**2) * y  # cross-track
    az = 3.0 * n**2 * z + 2.0 * n * vx  # radial
    return mass * np.stack([ax, ay, az], axis=-1)


def gravity_gradient_torque(inertia_body: np.ndarray, R: np.ndarray, n: float) -> np.ndarray:
    """3 n^2 (c x I c), c the radial unit vector in the body frame; returned in O. R: (..., 3, 3) body->O."""
    c = np.einsum("...ji,j->...i", R, np.array([0.0, 0.0, 1.0]))  # R^T e_z
    Ic = np.einsum("ij,...j->...i", inertia_body, c)
    tau_b = 3.0 * n**2 * np.cross(c, Ic)
    return np.einsum("...ij,...j->...i", R, tau_b)
