"""A scene-encoding observation for the learned policies: every obstacle, in the formation's
frame towards its goal (docs/learning.md, "A scene-encoding observation").

The envs' flat observation (docs/env.md) shows each base its two nearest obstacles; at level 2
that does not determine which way round the obstacles the expert's plan goes, and a policy
cloned on it drives into the first obstacle. :class:`SceneObservation` appends to the env's
observation a block computed from that observation and the scenario's obstacles only
(:func:`scene_block`):

* the frame: origin the formation's centre ``c`` (mean of the four bases' x, y), first axis the
  unit vector towards the goal formation's centre ``g`` (mean of the bases' goals), second axis
  its left normal; the block is invariant to translating and rotating the whole scene;
* ``|g − c|`` [m];
* per base: its position relative to ``c``, ``cos``/``sin`` of its heading and its goal offset,
  all in the frame (6 values, [m] or [-]);
* the end-effector's goal offset, x and y in the frame [m] (z is in the env's observation);
* :data:`MAX_SLOTS` obstacle slots ``(x, y, r, target, present)`` in the frame [m, m, m, -, -]:
  the obstacles nearest to ``c`` (at most ``slots``), ordered by their first coordinate (along
  the way to the goal), then empty slots of zeros (``present = 0``).

The block is a pure function of the env's observation and the scenario (no hidden state), so a
dataset of observations and scenario seeds can be re-encoded offline, and the same seed gives the
same block. The env is left as it is (its default observation and checkpoints unchanged).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

N_BASES = 4
PER_BASE = 14  # values per base in the env's observation (docs/env.md)
EE_GOAL = slice(62, 65)  # the end-effector's (goal − position) in the env's observation
MAX_SLOTS = 10  # obstacle slots of the block (the paper scenario has 10 obstacles)
SLOT = 5  # values per obstacle slot: x, y, r, target, present


def block_dim(slots: int = MAX_SLOTS) -> int:
    """Length of :func:`scene_block`'s output for ``slots`` obstacle slots."""
    return 1 + 6 * N_BASES + 2 + SLOT * slots


def goal_frame(obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """``(c (2,), R (2, 2), |g − c|)`` of one env observation ``obs (D,)``: the formation's
    centre [m], the rotation whose rows are the frame's axes (world → frame), and the distance
    to the goal formation's centre [m] (first axis +x of the world when that is < 1 mm)."""
    per = obs[: N_BASES * PER_BASE].reshape(N_BASES, PER_BASE).astype(float)
    c = per[:, 0:2].mean(axis=0)
    g = (per[:, 0:2] + per[:, 6:8]).mean(axis=0)
    d = float(np.linalg.norm(g - c))
    e1 = (g - c) / d if d > 1e-3 else np.array([1.0, 0.0])
    return c, np.array([e1, [-e1[1], e1[0]]]), d


def obstacle_slots(obstacles: np.ndarray, target: int, c: np.ndarray, R: np.ndarray,
                   slots: int = MAX_SLOTS) -> np.ndarray:
    """``(slots, 5)``: the obstacles ``(Q, ≥3)`` (x, y, r [m]) nearest to ``c`` (at most
    ``slots``) as ``(x, y, r, is_target, 1)`` in the frame ``(c, R)``, ordered by x in the frame
    (ties by y), then rows of zeros."""
    out = np.zeros((slots, SLOT))
    obstacles = np.asarray(obstacles, dtype=float)
    if len(obstacles) == 0:
        return out
    local = (obstacles[:, :2] - c) @ R.T
    near = np.argsort(np.linalg.norm(local, axis=1), kind="stable")[:slots]
    order = near[np.lexsort((local[near, 1], local[near, 0]))]
    n = len(order)
    out[:n, 0:2] = local[order]
    out[:n, 2] = obstacles[order, 2]
    out[:n, 3] = (order == target).astype(float)
    out[:n, 4] = 1.0
    return out


def scene_block(obs: np.ndarray, obstacles: np.ndarray, target: int,
                slots: int = MAX_SLOTS) -> np.ndarray:
    """The block (float32, :func:`block_dim`) of one env observation ``obs`` in the scene of
    ``obstacles (Q, ≥3)`` with target obstacle index ``target`` (the module docstring)."""
    obs = np.asarray(obs, dtype=float)
    per = obs[: N_BASES * PER_BASE].reshape(N_BASES, PER_BASE)
    c, R, d = goal_frame(obs)
    rel = (per[:, 0:2] - c) @ R.T
    heading = per[:, 2:4] @ R.T  # (cos θ, sin θ) turned into the frame
    goal = per[:, 6:8] @ R.T
    ee_goal = R @ obs[EE_GOAL][:2]
    parts = [np.array([d]), np.concatenate([rel, heading, goal], axis=1).ravel(), ee_goal,
             obstacle_slots(obstacles, target, c, R, slots).ravel()]
    return np.concatenate(parts).astype(np.float32)


def scene_blocks(obs: np.ndarray, obstacles: np.ndarray, target: int,
                 slots: int = MAX_SLOTS) -> np.ndarray:
    """:func:`scene_block` of each row of ``obs (N, D)`` (one scene), ``(N, block_dim)``."""
    return np.stack([scene_block(o, obstacles, target, slots) for o in np.asarray(obs)]) \
        if len(obs) else np.zeros((0, block_dim(slots)), np.float32)


class SceneObservation(gym.ObservationWrapper):  # type: ignore[type-arg]
    """The env's flat observation followed by :func:`scene_block` of the current scenario."""

    def __init__(self, env: gym.Env, slots: int = MAX_SLOTS) -> None:  # type: ignore[type-arg]
        super().__init__(env)
        base = env.observation_space
        if not isinstance(base, gym.spaces.Box) or len(base.shape) != 1:
            raise ValueError("SceneObservation: expected an env with a flat Box observation")
        if isinstance(slots, bool) or not isinstance(slots, int) or slots < 1:
            raise ValueError(f"slots = {slots!r}: expected an integer >= 1")
        self.slots = slots
        n = int(base.shape[0]) + block_dim(slots)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)

    def observation(self, observation: Any) -> np.ndarray:
        """``observation`` with the scene block appended."""
        scn = self.env.unwrapped.scenario  # type: ignore[attr-defined]
        block = scene_block(observation, scn.obstacles, scn.target_obstacle, self.slots)
        return np.concatenate([np.asarray(observation, np.float32), block])
