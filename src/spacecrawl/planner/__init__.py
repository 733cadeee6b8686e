"""Trajectory-optimization planner (paper §3): scenario -> NLP (formulation) -> IPOPT -> plan file.

    from spacecrawl.planner import load_scenario, solve, save_plan, load_plan, check_plan
    r = solve(load_scenario("case1-x")); save_plan(r.plan, "out/")
"""

from spacecrawl.plan.file import Plan, load_plan, save_plan

__all__ = ["Plan", "load_plan", "save_plan", "load_scenario", "solve", "check_plan"]


def __getattr__(name):  # heavy imports (casadi, mujoco) only when used
    if name == "load_scenario":
        from spacecrawl.planner.scenario import load_scenario
        return load_scenario
    if name == "solve":
        from spacecrawl.planner.solve import solve
        return solve
    if name == "check_plan":
        from spacecrawl.planner.checker import check_plan
        return check_plan
    raise AttributeError(name)
