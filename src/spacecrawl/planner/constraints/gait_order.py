"""Crawl order: one arm swings at a time (paper Case 1: three arms docked, one swinging).

The initial guess orders the swings (timing.py); with free switch times the optimizer would
otherwise stretch neighbouring swings until they overlap (measured on case1-x: two arms off the
surface 22 % of the time). Each swing must lift off no earlier than the previous swing in the
crawl order touches down: linear rows s_liftoff(next) - s_touchdown(prev) >= 0. A free start's
approach swings (all arms together, before the crawl) are exempt."""

from __future__ import annotations

import casadi as ca

from spacecrawl.planner.nlp import Problem

NAME = "gait_order"


def swings(parts) -> list[tuple[float, object, object]]:
    """(guess start, start expr, end expr) of every crawl swing, in time order."""
    out = []
    for arm in parts.arms:
        tl = arm.timeline
        for j, c in enumerate(tl.contact):
            if not c and j > 0:  # j == 0: the approach swing of a free start
                out.append((float(tl.guess[j]), arm.switch[j], arm.switch[j + 1]))
    return sorted(out, key=lambda s: s[0])


def add(prob: Problem, parts) -> None:
    sw = swings(parts)
    rows = [ca.SX(b[1]) - ca.SX(a[2]) for a, b in zip(sw, sw[1:])]
    if rows:
        prob.constrain(NAME, ca.vertcat(*rows), 0.0, ca.inf)
