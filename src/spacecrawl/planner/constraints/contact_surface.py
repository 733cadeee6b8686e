"""Docking on the map in contact: p_i^z = m(p_i^x, p_i^y) for every contact phase's (constant) EE
position. A docked start's first contact is fixed on the surface by its bounds instead."""

from __future__ import annotations

import casadi as ca

from spacecrawl.planner.nlp import Problem

NAME = "contact_surface"


def add(prob: Problem, parts) -> None:
    rows = []
    for arm in parts.arms:
        for c, fixed in zip(arm.contact_pos, arm.contact_pos_fixed):
            if not fixed:
                rows.append(c[2] - parts.surface.height_casadi(c[0], c[1]))
    if rows:
        prob.constrain(NAME, ca.vertcat(*rows), 0.0, 0.0)
