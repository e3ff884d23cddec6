"""Baselines the paper compares with, behind the same planner interface as the collaborative
planner: OMPL's planners for the bases (:mod:`planners.baselines.ompl_bases`)."""
