"""Planning on top of the model: samplers, RRT variants, end-effector search, smoothing, baselines.

Filled by the planner issue; depends on :mod:`mcdpr_gym` only.
"""
