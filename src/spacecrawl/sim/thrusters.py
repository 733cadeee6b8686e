"""Body thrusters: six non-negative forces along +x, -x, +y, -y, +z, -z of the body frame."""

from __future__ import annotations

import numpy as np


def split_thrust(command: np.ndarray, thrust_max: np.ndarray) -> np.ndarray:
    """One signed force per body axis (..., 3) -> the six non-negative thruster forces (..., 6),
    each clipped to its limit. Only one thruster of each opposed pair fires."""
    c = np.asarray(command, dtype=float)
    six = np.empty(c.shape[:-1] + (6,))
    six[..., 0::2] = np.maximum(c, 0.0)
    six[..., 1::2] = np.maximum(-c, 0.0)
    return np.minimum(six, thrust_max)


def net_thrust(six: np.ndarray) -> np.ndarray:
    """The six thruster forces (..., 6) -> net body-frame force (..., 3)."""
    six = np.asarray(six, dtype=float)
    return six[..., 0::2] - six[..., 1::2]
