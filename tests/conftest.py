import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
os.environ.setdefault("MUJOCO_GL", "osmesa")  # headless offscreen rendering
if "SPACECRAWL_CACHE_DIR" not in os.environ:  # never read or fill the user's solver cache
    import tempfile
    os.environ["SPACECRAWL_CACHE_DIR"] = tempfile.mkdtemp(prefix="spacecrawl-test-cache-")


@pytest.fixture(scope="session")
def robot():
    from spacecrawl.robot import load_robot
    return load_robot("reference")
