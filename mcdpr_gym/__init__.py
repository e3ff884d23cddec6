"""mcdpr-gym: simulator, planners and environments for mobile cable-driven parallel robots.

Importing the package registers the Gymnasium environments (:data:`mcdpr_gym.envs.ENV_IDS`);
PyBullet is imported only when a PyBullet env is made.
"""

from mcdpr_gym.envs import ENV_IDS

__all__ = ["ENV_IDS"]
