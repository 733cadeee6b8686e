"""Body thrusters: six non-negative forces along +x, -x, +y, -y, +z, -z of the body frame."""

from __future__ import annotations

import numpy as np
import torch


def split_thrust(command, thrust_max):
    """One signed force per body axis (..., 3) -> the six non-negative thruster forces (..., 6),
    each clipped to its limit. Only one thruster of each opposed pair fires. NumPy arrays or
    torch tensors (the simulator's step, on its device)."""
    if torch.is_tensor(command):
        six = torch.stack([command.clamp(min=0.0), (-command).clamp(min=0.0)], -1).flatten(-2)
        return torch.minimum(six, torch.as_tensor(thrust_max, dtype=command.dtype, device=command.device))
    c = np.asarray(command, dtype=float)
    six = np.empty(c.shape[:-1] + (6,))
    six[..., 0::2] = np.maximum(c, 0.0)
    six[..., 1::2] = np.maximum(-c, 0.0)
    return np.minimum(six, thrust_max)


def net_thrust(six: np.ndarray) -> np.ndarray:
    """The six thruster forces (..., 6) -> net body-frame force (..., 3)."""
    six = np.asarray(six, dtype=float)
    return six[..., 0::2] - six[..., 1::2]
