"""Learning the tracking controller (paper §4, §5.1.2, Appendix A.2-A.4) with PPO (rsl_rl 5.5.1).

Read in this order: config.py (TrainConfig, TOML in configs/training/), the two target sources,
plan_library.py (planner windows: what the shipped policies train on) and crawl_library.py
(synthetic crawls from targets.py, with curriculum.py), observations.py (one observation builder
for training and deployment), residual.py (the action on its base controller), rewards.py (named
terms), env.py (the one VecEnv, on either source and in either action mode), rsl_adapter.py (the
only place rsl_rl's config schema appears), train.py (the loop), commands.py (`spacecrawl train`,
`ship`).
Kinematics (robot/kinematics.py), the dock gate (control/docking.py) and the randomization
(control/randomize.py) are the controllers' own.
The deployed controller is learn/controller.py; the shipped policy lives in learn/policy/.
"""
