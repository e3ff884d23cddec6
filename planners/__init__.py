"""Planning on top of the model: samplers, RRT variants, end-effector search, smoothing, baselines.

Depends on :mod:`mcdpr_gym` only (docs/planner.md).
"""
