"""Footholds on the surface patch: every free contact position lies over the surface's extent,
MARGIN inside its edges (a plate has edges; the simulator does not dock beyond them). Linear rows
in the contact positions. A docked start's first contact is checked in formulation.validate."""

from __future__ import annotations

import casadi as ca
import numpy as np

from spacecrawl.planner.nlp import Problem

NAME = "surface_extent"
MARGIN = 0.05  # m: a docking pad's radius, so the whole pad is over the surface


def add(prob: Problem, parts) -> None:
    (rx, ry), (cx, cy) = parts.surface.extent, parts.surface.center
    half = np.array([rx - MARGIN, ry - MARGIN])
    rows = [c[:2] - ca.DM([cx, cy]) for arm in parts.arms
            for c, fixed in zip(arm.contact_pos, arm.contact_pos_fixed) if not fixed]
    if rows:
        prob.constrain(NAME, ca.vertcat(*rows), np.tile(-half, len(rows)), np.tile(half, len(rows)))
