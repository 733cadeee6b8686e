"""A body reference a replan is pulled towards: the body's position and Euler angles at every knot,
and the weight of the pull, as variables fixed by their bounds.

A plan has weight 0 (the term vanishes). A replan (planner/replan.py) fixes the reference to the
plan it replans and a weight > 0: because they are variables and not constants, the same compiled
problem (and its cached derivatives) serves both, and IPOPT removes them as fixed variables.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from spacecrawl.planner.nlp import Problem


@dataclass
class Reference:
    pos: Any  # (K, 3) SX, one row per body knot
    euler: Any  # (K, 3) SX
    weight: Any  # SX scalar


def body_reference(prob: Problem, pos: np.ndarray, euler: np.ndarray) -> Reference:
    """pos, euler (K, 3): the values the reference starts at (the initial guess; unused at weight 0)."""
    P = prob.variable("reference.pos", pos.shape, pos, pos, pos)
    E = prob.variable("reference.euler", euler.shape, euler, euler, euler)
    w = prob.variable("reference.weight", (1,), 0.0, 0.0, 0.0)
    return Reference(P, E, w[0])
