"""A features extractor that standardises the observation, for SB3 policies.

The env's observation mixes metres across the arena, clearances of up to 10 m and shares of
``t_max`` (docs/env.md); an MLP fits the level-2 expert better on standardised inputs. The
statistics are fixed buffers of the policy (saved in its zip), so a model needs no
``VecNormalize`` wrapper to run: ``PPO.load(path)`` rebuilds it from its ``policy_kwargs``.
"""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


class Standardize(BaseFeaturesExtractor):
    """``(obs − mean) / std`` of a flat Box observation; ``mean``, ``std`` of its length."""

    def __init__(self, observation_space: gym.spaces.Box, mean: Sequence[float],
                 std: Sequence[float]) -> None:
        dim = int(observation_space.shape[0])
        if len(mean) != dim or len(std) != dim or min(std) <= 0:
            raise ValueError(f"mean, std: expected {dim} values each, std > 0; got "
                             f"{len(mean)}, {len(std)}")
        super().__init__(observation_space, features_dim=dim)
        self.mean: torch.Tensor
        self.std: torch.Tensor
        self.register_buffer("mean", torch.as_tensor(mean, dtype=torch.float32))
        self.register_buffer("std", torch.as_tensor(std, dtype=torch.float32))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        return (observations.float() - self.mean) / self.std
