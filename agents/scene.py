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
from scipy.sparse.csgraph import dijkstra

N_BASES = 4
PER_BASE = 14  # values per base in the env's observation (docs/env.md)
EE_GOAL = slice(62, 65)  # the end-effector's (goal − position) in the env's observation
MAX_SLOTS = 10  # obstacle slots of the block (the paper scenario has 10 obstacles)
SLOT = 5  # values per obstacle slot: x, y, r, target, present
RING = 12  # route guide: nodes around each grown obstacle
RING_GAP = 0.08  # route guide: the ring lies this far outside the grown disk [m]
GROW = 0.3  # route guide: obstacles grown by the base radius 0.2 m and a clearance 0.1 m [m]
ROUTE_PER_BASE = 4  # route block: direction (2), distance to the waypoint, route length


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


def segments_clear(a: np.ndarray, b: np.ndarray, centres: np.ndarray, clear: np.ndarray
                   ) -> np.ndarray:
    """Flags ``(A, B)``: the segment ``a[i] → b[k]`` (points [m]) keeps more than ``clear[q]``
    from every centre ``q`` [m] (``clear (Q,)``, or ``(A, 1, Q)`` per start point)."""
    ab = b[None, :, None, :] - a[:, None, None, :]
    ap = centres[None, None, :, :] - a[:, None, None, :]
    denom = np.sum(ab * ab, axis=-1)
    s = np.clip(np.sum(ap * ab, axis=-1) / np.where(denom > 0, denom, 1.0), 0.0, 1.0)
    return np.all(np.linalg.norm(ap - s[..., None] * ab, axis=-1) > clear, axis=-1)


class RouteGuide:
    """Each base's shortest way to its goal round the obstacles grown by ``grow`` [m]: the
    visibility graph of rings of :data:`RING` nodes round the grown disks (inside the arena
    ``(x0, y0, x1, y1)`` less ``margin`` [m]), with every node's shortest distance to each
    base's goal (Dijkstra, once per scenario). :meth:`waypoint` gives the next corner from any
    point. A geometric heuristic, not learned: the route block of :class:`SceneObservation`."""

    def __init__(self, obstacles: np.ndarray, goals: np.ndarray, arena: np.ndarray,
                 grow: float = GROW, margin: float = 0.2) -> None:
        obstacles = np.asarray(obstacles, dtype=float).reshape(-1, np.shape(obstacles)[-1])
        self.centres = obstacles[:, :2]
        self.clear = obstacles[:, 2] + grow
        self.goals = np.asarray(goals, dtype=float)[:, :2]
        lo = np.asarray(arena[:2], dtype=float) + margin
        hi = np.asarray(arena[2:4], dtype=float) - margin
        ang = np.linspace(0.0, 2.0 * np.pi, RING, endpoint=False)
        unit = np.column_stack([np.cos(ang), np.sin(ang)])
        pts = (self.centres[:, None, :] + (self.clear[:, None, None] + RING_GAP)
               * unit[None]).reshape(-1, 2)
        free = np.all(np.linalg.norm(pts[:, None] - self.centres[None], axis=-1) > self.clear,
                      axis=-1) if len(self.centres) else np.ones(len(pts), bool)
        self.nodes = pts[np.all((pts >= lo) & (pts <= hi), axis=-1) & free]
        k = len(self.nodes)
        self.to_goal = np.full((len(self.goals), k), np.inf)  # node → goal j [m]
        for j, g in enumerate(self.goals):
            P = np.vstack([g[None], self.nodes])
            ok = segments_clear(P, P, self.centres, self.clear)
            w = np.where(ok, np.linalg.norm(P[:, None] - P[None], axis=-1), 0.0)
            np.fill_diagonal(w, 0.0)
            self.to_goal[j] = dijkstra(w, directed=False, indices=0)[1:]

    def waypoints(self, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(W (4, 2), length (4,))``: for each base ``j`` at ``P[j]`` [m] the next corner of
        its shortest way to its goal and that way's length [m]. Obstacles whose grown disk
        holds the base are ignored for it; the goal itself when nothing is reachable."""
        P = np.asarray(P, dtype=float)[:, :2]
        inside = np.linalg.norm(P[:, None] - self.centres[None], axis=-1) <= self.clear
        clear = np.where(inside, -np.inf, self.clear[None])  # (4, Q): per base
        to_goal = segments_clear(P, self.goals, self.centres, clear[:, None, :])
        length = np.where(np.diagonal(to_goal), np.linalg.norm(self.goals - P, axis=-1),
                          np.inf)
        W = self.goals.copy()
        if len(self.nodes):
            vis = segments_clear(P, self.nodes, self.centres, clear[:, None, :])
            cost = np.where(vis, np.linalg.norm(self.nodes[None] - P[:, None], axis=-1)
                            + self.to_goal, np.inf)
            k = np.argmin(cost, axis=1)
            c = cost[np.arange(len(P)), k]
            better = c < length
            W[better], length[better] = self.nodes[k[better]], c[better]
        lost = ~np.isfinite(length)
        length[lost] = np.linalg.norm(self.goals[lost] - P[lost], axis=-1)
        return W, length


def route_block(obs: np.ndarray, guide: RouteGuide) -> np.ndarray:
    """Per base, in the goal frame of :func:`goal_frame`: the unit vector towards the next
    corner of its :class:`RouteGuide` way, the distance to that corner and the way's length [m]
    (``4 · ROUTE_PER_BASE`` values, float32)."""
    obs = np.asarray(obs, dtype=float)
    per = obs[: N_BASES * PER_BASE].reshape(N_BASES, PER_BASE)
    _, R, _ = goal_frame(obs)
    W, length = guide.waypoints(per[:, 0:2])
    d = W - per[:, 0:2]
    n = np.linalg.norm(d, axis=-1)
    unit = np.where(n[:, None] > 1e-6, d / np.maximum(n, 1e-6)[:, None], 0.0) @ R.T
    return np.column_stack([unit, n, length]).ravel().astype(np.float32)


def scenario_guide(scenario: Any, grow: float = GROW) -> RouteGuide:
    """The :class:`RouteGuide` of a scenario (its obstacles, bases' goals and arena)."""
    return RouteGuide(scenario.obstacles, scenario.bases_goal, scenario.arena, grow)


class SceneObservation(gym.ObservationWrapper):  # type: ignore[type-arg]
    """The env's flat observation followed by :func:`scene_block` of the current scenario and,
    with ``route``, :func:`route_block` of its :class:`RouteGuide`."""

    def __init__(self, env: gym.Env, slots: int = MAX_SLOTS,  # type: ignore[type-arg]
                 route: bool = False) -> None:
        super().__init__(env)
        base = env.observation_space
        if not isinstance(base, gym.spaces.Box) or len(base.shape) != 1:
            raise ValueError("SceneObservation: expected an env with a flat Box observation")
        if isinstance(slots, bool) or not isinstance(slots, int) or slots < 1:
            raise ValueError(f"slots = {slots!r}: expected an integer >= 1")
        self.slots, self.route = slots, bool(route)
        self._guide: tuple[Any, RouteGuide] | None = None  # (scenario, its guide)
        n = int(base.shape[0]) + block_dim(slots) + (N_BASES * ROUTE_PER_BASE if route else 0)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)

    def observation(self, observation: Any) -> np.ndarray:
        """``observation`` with the scene block appended."""
        scn = self.env.unwrapped.scenario  # type: ignore[attr-defined]
        parts = [np.asarray(observation, np.float32),
                 scene_block(observation, scn.obstacles, scn.target_obstacle, self.slots)]
        if self.route:
            if self._guide is None or self._guide[0] is not scn:
                self._guide = (scn, scenario_guide(scn))
            parts.append(route_block(observation, self._guide[1]))
        return np.concatenate(parts)
