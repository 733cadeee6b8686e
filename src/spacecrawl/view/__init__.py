"""The browser viewer: a plan, a tracking run or a faults run in an interactive 3D scene."""
