"""spacecrawl: plan and control free-flying multi-arm robots on a spacecraft hull."""

from importlib import resources
from pathlib import Path

__version__ = "0.1.0"


def config_dir() -> Path:
    """Folder of the built-in configs (robots/, scenarios/, training/)."""
    return Path(str(resources.files("spacecrawl") / "configs"))
