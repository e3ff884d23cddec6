"""Learning on top of the environment and the planners: demonstrations, imitation, RL, benchmarks.

Filled by the learning issue; depends on :mod:`planners` and :mod:`mcdpr_gym`.
"""
