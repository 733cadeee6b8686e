"""Learning the tracking controller (paper §4, §5.1.2, Appendix A.2-A.4) with PPO (rsl_rl 5.5.1).

Read in this order: config.py (TrainConfig, TOML in configs/training/), targets.py (what is
tracked: synthetic crawl motions with the gait, or a plan), observations.py (one observation
builder for training and deployment), rewards.py (named terms), curriculum.py, env.py (the VecEnv
on synthetic targets),
plan_library.py + residual.py + plan_env.py (the VecEnv on planner windows, residual on the
impedance baseline: what the shipped `cpu` policy trains on), rsl_adapter.py (the only place
rsl_rl's config schema appears), train.py (the loop), commands.py (`spacecrawl train`, `ship`).
Kinematics (robot/kinematics.py), the dock gate (control/docking.py) and the randomization
(control/randomize.py) are the controllers' own.
The deployed controller is learn/controller.py; the shipped policy lives in learn/policy/.
"""
