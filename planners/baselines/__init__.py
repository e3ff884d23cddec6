"""Baselines the paper compares with, behind the same planner interface as the collaborative
planner: OMPL's planners for the bases (:mod:`planners.baselines.ompl_bases`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planners.samplers import SamplingContext


@dataclass
class StandInSampler:
    """Stands in for the sampler in the plan's stats of a planner that does not sample with
    ours (OMPL, the Iterative Algorithm, the NLP): ``name`` only; :meth:`sample` is never
    called."""

    name: str

    def sample(self, rng: np.random.Generator, ctx: SamplingContext) -> np.ndarray:
        raise NotImplementedError(f"{self.name}: this planner does not use a sampler")
