"""Swing clearance (paper eq. 8): in the middle of each swing (normalized phase time in
[CLEAR_FROM, 1 - CLEAR_FROM]) the EE stays delta above the surface, and never below it elsewhere
in the swing. Sampled `swing_samples` times per swing polynomial, in phase-local time, so the
samples need no segment selection and follow the phase when its duration changes."""

from __future__ import annotations

import casadi as ca
import numpy as np

from spacecrawl.planner.nlp import Problem

NAME = "swing_clearance"
CLEAR_FROM = 0.25  # fraction of the swing at each end where the EE lifts off / sets down


def clearance_bound(sigma: np.ndarray, delta: float) -> np.ndarray:
    """Lower bound on EE height above the surface at normalized swing time sigma."""
    sigma = np.asarray(sigma, float)
    return np.where((sigma >= CLEAR_FROM - 1e-9) & (sigma <= 1 - CLEAR_FROM + 1e-9), delta, 0.0)


def add(prob: Problem, parts) -> None:
    rows, lb, times = [], [], []
    ns = parts.disc.swing_samples
    for arm in parts.arms:
        for idx in arm.swing_pieces:
            n = len(idx)
            for k, pi in enumerate(idx):
                piece = arm.motion.pieces[pi]
                for q in range(1, ns + 1):
                    s = q / ns
                    sigma = (k + s) / n
                    if sigma >= 1 - 1e-9:
                        continue  # touch-down: the contact constraint holds there
                    p = piece.local(s)
                    rows.append(p[2] - parts.surface.height_casadi(p[0], p[1]))
                    lb.append(float(clearance_bound(sigma, parts.clearance)))
                    times.append(piece.start + s * piece.dur)
    if rows:
        prob.constrain(NAME, ca.vertcat(*rows), np.array(lb), np.inf, times=times)
