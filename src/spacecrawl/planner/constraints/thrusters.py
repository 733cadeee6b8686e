"""Each of the six thrusters is non-negative and bounded: the net body-frame thrust per axis lies in
[-max(-axis), +max(+axis)] (the pair then splits it into its positive and negative parts, one of
them zero). Enforced at the spline nodes by bounds and between them every disc.thrust_dt s."""

from __future__ import annotations

import casadi as ca
import numpy as np

from spacecrawl.planner.nlp import Problem

NAME = "thrusters"


def axis_bounds(thrust_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    tm = np.asarray(thrust_max, float)
    return -tm[1::2], tm[0::2]


def add(prob: Problem, parts) -> None:
    if not parts.thrusters_on:
        return
    lo, hi = axis_bounds(parts.model.thrust_max)
    rows = [parts.thrust.at(float(t), 0) for t in parts.thrust_times]
    prob.constrain(NAME, ca.vertcat(*rows), np.tile(lo, len(rows)), np.tile(hi, len(rows)),
                   times=np.repeat(parts.thrust_times, 3))
