"""Constraint families, one per file. Each exposes `add(prob, parts)`; `parts` is the assembled
set of splines (formulation.Parts). Start and goal pose and rest at both ends are variable bounds
(variables/base.py); EE stationarity in contact holds by construction (one constant per contact)."""
