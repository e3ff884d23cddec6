"""Samplers of base configurations ``M_rand (4, 2)``: the RRT's one injection point.

A sampler sees the tree through a :class:`SamplingContext` — including the per-vertex extension
statistics that the adaptive sampler (paper Algorithm 2) needs — and draws from the random
generator it is given (never a global one). A learned sampler plugs in the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass
class SamplingContext:
    """What a sampler may look at: the goal, the base workspace and the tree's statistics."""

    goal: np.ndarray  # (4, 2) base goals [m]
    lower: np.ndarray  # (2,) lower corner of the base workspace W_m [m]
    upper: np.ndarray  # (2,) upper corner [m]
    r_gc: float  # initial goal-circle radius [m] (Table 1)
    parent: int  # index of M_parent: the frontier (last vertex added or last extended from)
    positions: np.ndarray  # (V, 4, 2) vertex positions [m]
    goal_extended: np.ndarray  # (V, 4) bool: extension towards goal j tried from vertex
    tries: np.ndarray  # (V, 4) extensions attempted from each vertex, per base
    fails: np.ndarray  # (V, 4) of which failed, per base
    active_from: int  # vertices before this index are outside Nearest's range


class Sampler(Protocol):
    """Draws ``M_rand``; ``name`` appears in the plan's stats."""

    name: str

    def sample(self, rng: np.random.Generator, ctx: SamplingContext) -> np.ndarray:
        """A base configuration ``(4, 2)`` [m]."""
        ...


def uniform_bases(rng: np.random.Generator, ctx: SamplingContext) -> np.ndarray:
    """``Uniform(W_m)`` for all four bases, ``(4, 2)`` [m]."""
    return rng.uniform(ctx.lower, ctx.upper, size=(4, 2))


def in_circle(rng: np.random.Generator, centre: np.ndarray, radius: float) -> np.ndarray:
    """A point drawn uniformly in the disc of ``radius`` [m] around ``centre (2,)``."""
    r = radius * np.sqrt(rng.uniform())
    a = rng.uniform(0.0, 2.0 * np.pi)
    return centre + r * np.array([np.cos(a), np.sin(a)])


@dataclass
class UniformSampler:
    """Plain RRT sampling: every base uniform in the workspace."""

    name: str = "uniform"

    def sample(self, rng: np.random.Generator, ctx: SamplingContext) -> np.ndarray:
        return uniform_bases(rng, ctx)


@dataclass
class GoalBiasSampler:
    """The paper's "without adaptive sampling" variant: ``M_goal`` with probability ``p``."""

    p: float = 0.5
    name: str = "goal-bias"

    def sample(self, rng: np.random.Generator, ctx: SamplingContext) -> np.ndarray:
        if rng.uniform() < self.p:
            return ctx.goal.copy()
        return uniform_bases(rng, ctx)


@dataclass
class AdaptiveSampler:
    """Adaptive goal-biased sampling (paper Algorithm 2, as reconstructed in docs/planner.md).

    Per base j, from the frontier vertex ``M_parent``: if the goal has not yet been tried from it
    (``Goal_extended[j]`` false), ``m_rand_j = m_goal_j`` — a greedy step. Otherwise, with the
    probability of the parent's failure rate for base j, ``Uniform(W_m)`` (explore when stuck);
    else ``GoalCircle(m_goal_j, r_gc_j)`` with ``r_gc_j = max(r_gc, ‖m_goal_j − m_r_j‖)``, where
    ``m_r_j`` is base j at the vertex with the highest failure rate for j: the circle widens to
    reach where the tree is stuck.
    """

    name: str = "adaptive"

    def sample(self, rng: np.random.Generator, ctx: SamplingContext) -> np.ndarray:
        out = np.empty((4, 2))
        p = ctx.parent
        rate = ctx.fails[p] / np.maximum(1, ctx.tries[p])
        radii = None
        for j in range(4):
            if not ctx.goal_extended[p, j]:
                out[j] = ctx.goal[j]
                continue
            if rng.uniform() < rate[j]:
                out[j] = rng.uniform(ctx.lower, ctx.upper)
            else:
                radii = self._radii(ctx) if radii is None else radii
                out[j] = in_circle(rng, ctx.goal[j], radii[j])
        return np.clip(out, ctx.lower, ctx.upper)

    @staticmethod
    def _radii(ctx: SamplingContext) -> np.ndarray:
        """Goal-circle radius [m] per base: ``r_gc``, widened to reach base j at the active
        vertex with the highest failure rate for j."""
        lo = ctx.active_from
        rates = ctx.fails[lo:] / np.maximum(1, ctx.tries[lo:])  # (V', 4)
        worst = lo + np.argmax(rates, axis=0)
        reach = np.linalg.norm(ctx.goal - ctx.positions[worst, np.arange(4)], axis=-1)
        return np.where(np.any(rates > 0.0, axis=0), np.maximum(ctx.r_gc, reach), ctx.r_gc)


def _to_goal(M: np.ndarray, goal: np.ndarray) -> float:
    """Eq. 15 distance [m] from configuration ``M (4, 2)`` to the goal: summed base distances
    (NumPy adds four terms in order, as the compiled loop does)."""
    return float(np.sum(np.linalg.norm(goal - M, axis=-1)))


@dataclass
class MixtureSampler:
    """Algorithm 2 with its exploration partly replaced by a proposal distribution's samples
    ``pool (P, 4, 2)`` [m] (a learned model's or a heuristic's).

    Where Algorithm 2 takes a greedy goal step (a base whose goal was not yet tried from the
    frontier), it is kept. Otherwise, with probability ``lam``, a configuration is drawn from the
    pool and used if it lies closer to the goal than the frontier (eq. 15 distances), so that
    proposals behind the search do not pull it back; every other draw is Algorithm 2's, which
    keeps the planner probabilistically complete.

    Draws pick from the pool with the planner's generator (``rng.integers``), so that a run is
    reproducible and the proposal's cost is paid once per plan. ``lam = 0`` or an empty pool
    never touches the generator beyond what the adaptive sampler does: the plan is the plain
    adaptive planner's, byte for byte.
    """

    pool: np.ndarray
    lam: float
    name: str = "mixture"
    fallback: AdaptiveSampler = field(default_factory=AdaptiveSampler)

    def __post_init__(self) -> None:
        if isinstance(self.lam, bool) or not isinstance(self.lam, (int, float)) \
                or not 0.0 <= self.lam <= 1.0:
            raise ValueError(f"lam = {self.lam!r}: expected a probability in [0, 1]")
        pool = np.array(self.pool, dtype=float)  # a writable copy (the compiled loop's type)
        if pool.ndim != 3 or pool.shape[1:] != (4, 2) or not np.all(np.isfinite(pool)):
            raise ValueError(f"pool: expected finite configurations of shape (P, 4, 2), got "
                             f"shape {pool.shape}")
        self.pool = pool

    @property
    def active(self) -> bool:
        """Whether the pool is ever drawn from (``lam > 0`` and a non-empty pool)."""
        return self.lam > 0.0 and len(self.pool) > 0

    def sample(self, rng: np.random.Generator, ctx: SamplingContext) -> np.ndarray:
        if self.active and ctx.goal_extended[ctx.parent].all() and rng.uniform() < self.lam:
            pick = self.pool[rng.integers(len(self.pool))]
            if _to_goal(pick, ctx.goal) < _to_goal(ctx.positions[ctx.parent], ctx.goal):
                return np.clip(pick, ctx.lower, ctx.upper)
        return self.fallback.sample(rng, ctx)


SAMPLERS = {"uniform": UniformSampler, "goal-bias": GoalBiasSampler, "adaptive": AdaptiveSampler}
