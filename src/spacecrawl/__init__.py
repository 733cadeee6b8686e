"""spacecrawl: plan and control free-flying multi-arm robots on a spacecraft hull."""

import os
import sys
from importlib import resources
from pathlib import Path

# True when MUJOCO_GL is ours, not the user's: the CLI may then turn GL off for a command that never
# renders (cli.py), since MuJoCo's import of an OpenGL backend costs ~0.8 s
GL_DEFAULTED = "MUJOCO_GL" not in os.environ and sys.platform.startswith("linux") \
    and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
if GL_DEFAULTED:
    # headless: MuJoCo would pick GLFW on its import and warn twice; offscreen rendering is OSMesa's
    os.environ["MUJOCO_GL"] = "osmesa"

__version__ = "0.1.0"


def config_dir() -> Path:
    """Folder of the built-in configs (robots/, scenarios/, training/)."""
    return Path(str(resources.files("spacecrawl") / "configs"))
