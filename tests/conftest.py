import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("MUJOCO_GL", "osmesa")  # headless offscreen rendering
os.environ["SPACECRAWL_CACHE_DIR"] = "off"  # the default, whatever the user's own cache; cache tests opt in


@pytest.fixture(scope="session")
def robot():
    from spacecrawl.robot import load_robot
    return load_robot("reference")
