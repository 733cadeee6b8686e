"""The plan contract, at the bottom of the stack: the plan file (file.py, written by the planner),
the trackable plan (track.py), one plan bank with NumPy and torch views (bank.py) and one targets
type (targets.py). Planner, control, learn and evaluate all read plans through this package.
"""
