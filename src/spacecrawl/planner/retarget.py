"""A remembered solution moved to a new start and goal: the initial point of a warm start from
the plan memory (planner/memory.py).

The body's nodes (and the body reference's) are offset by a smooth blend from the start's change
to the goal's, the blend that the crawl guess uses (formulation.body_guess); every foothold and
swing node follows the body at its time: translated with it and turned by its change of yaw about
it, its height kept (the surface's); a variable the new scenario fixes takes its value. Forces, thrust and switch times are kept; the lifted samples
are recomputed from the moved variables. On case1-x's goal moved 12 cm, 6 cm and 0.06 rad the
timing-held warm solve then took 7 IPOPT iterations instead of 9 (docs/decisions.md).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from spacecrawl.planner.variables.base import smoothstep


def retarget(x: np.ndarray, poses: np.ndarray, comp: Any, sc: Any, since: float = 0.0) -> np.ndarray:
    """x (a solution of comp's structure, solve.Compiled, for the (4, 3) poses start_pos,
    start_euler, goal_pos, goal_euler) moved to scenario sc's poses. since: the blend from the
    start's change to the goal's runs from this time on (a goal changed mid-run, by a replan:
    the plan before it stays as it was)."""
    from spacecrawl.planner.solve import arrays_for

    form = comp.form
    prob, tk = form.prob, form.parts.knots
    new = np.array([sc.start_pos, sc.start_euler, sc.goal_pos, sc.goal_euler], float)
    d = new - np.asarray(poses, float)
    x = np.array(x, float).copy()
    T = sc.duration
    span = T - since
    s, sd = smoothstep((tk - since) / span)

    def view(name: str) -> np.ndarray:
        b = prob.blocks[name]
        return x[b.offset:b.offset + int(np.prod(b.shape))].reshape(b.shape)  # a view into x

    P_old, E_old = view("base_pos.value").copy(), view("base_euler.value").copy()
    for name, d0, d1 in (("base_pos", d[0], d[2]), ("base_euler", d[1], d[3])):
        view(f"{name}.value")[:] += d0 + np.outer(s, d1 - d0)
        view(f"{name}.deriv")[:] += np.outer(sd / span, d1 - d0)
    for name, d0, d1 in (("reference.pos", d[0], d[2]), ("reference.euler", d[1], d[3])):
        if name in prob.blocks:
            view(name)[:] += d0 + np.outer(s, d1 - d0)
    P_new, E_new = view("base_pos.value"), view("base_euler.value")

    def follow(points: np.ndarray, t: np.ndarray) -> np.ndarray:
        """Points carried by the body at times t: its translation and its change of yaw, height kept."""
        at = lambda A: np.stack([np.interp(t, tk, A[:, k]) for k in range(3)], -1)  # noqa: E731
        p_old, p_new = at(P_old), at(P_new)
        yaw = np.interp(t, tk, E_new[:, 2] - E_old[:, 2])
        c, si = np.cos(yaw), np.sin(yaw)
        r = points - p_old
        out = points.copy()
        out[:, 0] = p_new[:, 0] + c * r[:, 0] - si * r[:, 1]
        out[:, 1] = p_new[:, 1] + si * r[:, 0] + c * r[:, 1]
        return out

    for arm in form.parts.arms:
        a = arm.arm
        edges = np.concatenate([[0.0], view(f"ee.{a}.switch"), [T]])
        flags = list(arm.timeline.contact)
        mid = 0.5 * (edges[:-1] + edges[1:])
        footholds = view(f"ee.{a}.contact_pos")
        stance = [j for j, c in enumerate(flags) if c][-len(footholds):]  # a docked start's may be a constant
        footholds[:] = follow(footholds, mid[stance])
        for j, c in enumerate(flags):
            name = f"ee.{a}.swing[{j}].value"
            if not c and name in prob.blocks:
                nodes = view(name)
                nodes[:] = follow(nodes, np.linspace(edges[j], edges[j + 1], len(nodes)))
    arr = arrays_for(comp, sc)
    fixed = arr["lbx"] == arr["ubx"]  # what sc fixes (a docked start's foothold, the start and goal nodes)
    x[fixed] = arr["lbx"][fixed]
    if prob.lifted:
        first = prob.blocks[prob.lifted[0][0]].offset
        x[first:] = np.array(comp.lift_fn(x)).ravel()
    return x
