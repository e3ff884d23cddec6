"""Simulation: the PyBullet world (:mod:`mcdpr_gym.sim.bullet`, the one place that imports
pybullet) and checks of the physics against the model (:mod:`mcdpr_gym.sim.tipping_check`)."""
