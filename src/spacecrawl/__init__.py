"""spacecrawl: plan and control free-flying multi-arm robots on a spacecraft hull."""

import os
import sys
from importlib import resources
from pathlib import Path

if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
    # headless: MuJoCo would pick GLFW on its import and warn twice; offscreen rendering is OSMesa's
    os.environ.setdefault("MUJOCO_GL", "osmesa")

__version__ = "0.1.0"


def config_dir() -> Path:
    """Folder of the built-in configs (robots/, scenarios/, training/)."""
    return Path(str(resources.files("spacecrawl") / "configs"))
