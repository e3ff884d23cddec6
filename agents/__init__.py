"""Learning on top of the environment and the planners: demonstrations, imitation, RL, benchmarks.

Depends on :mod:`planners` and :mod:`mcdpr_gym` (docs/learning.md).
"""
