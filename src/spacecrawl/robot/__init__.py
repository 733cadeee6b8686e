"""The robot: its description (config), the MuJoCo model built from it, its centroidal model."""

from spacecrawl.robot.description import RobotDescription, load_robot

__all__ = ["RobotDescription", "load_robot"]
