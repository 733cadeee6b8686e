import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture(scope="session")
def robot():
    from spacecrawl.robot import load_robot
    return load_robot("reference")
