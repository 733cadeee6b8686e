import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("MUJOCO_GL", "osmesa")  # headless offscreen rendering
os.environ["SPACECRAWL_CACHE_DIR"] = "off"  # the default, whatever the user's own cache; cache tests opt in
os.environ["CC"] = "/nonexistent/cc"  # no background compilation of a structure (planner/compiled.py) unless a test asks


@pytest.fixture(scope="session")
def robot():
    from spacecrawl.robot import load_robot
    return load_robot("reference")


@pytest.fixture(scope="module")
def two_crawls():
    """Two short synthetic crawls at the control rate (forwards and backwards): plans for the
    training environment that need no solve."""
    from synthetic_plans import crawl_plan
    from spacecrawl.robot import load_robot

    desc = load_robot("reference")
    return [crawl_plan(desc, T=4.0, dx=0.08).subsampled(desc.policy_hz),
            crawl_plan(desc, T=5.0, dx=-0.06).subsampled(desc.policy_hz)]
