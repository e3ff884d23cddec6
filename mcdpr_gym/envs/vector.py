"""A native Gymnasium ``VectorEnv`` of the kinematic MCDPR: N robots stepped in one compiled call
(:mod:`mcdpr_gym.envs.fused`, numba threads over the envs; ``threads=1`` or ``MCDPR_THREADS=1``
for one) or, with ``MCDPR_KERNELS=numpy``, in one batched NumPy call (the reference), with the
spaces, reward and episode end of :class:`~mcdpr_gym.envs.mcdpr_v0.MCDPREnv`.

Made by ``gymnasium.make_vec("mcdpr_gym/MCDPRKinematic-v0", num_envs=N)`` (or the goal-conditioned
id). Autoreset follows Gymnasium's NEXT_STEP mode: the step after an episode ends resets that env
(its action is ignored, reward 0, not terminated). Episodes draw their scenario from a pool of
``pool_size`` paper-style scenarios generated from the seed at the first ``reset`` (a new
scenario costs milliseconds; thousands of envs reset every step), at ``difficulty`` (0 … 3,
:data:`mcdpr_gym.scenario.DIFFICULTIES`; the paper task by default): ``difficulty=`` or
``reset(options={"difficulty": k})`` draw a new pool, :meth:`MCDPRVectorEnv.set_difficulty`
appends one that only the next episodes draw from (a curriculum's step).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from mcdpr_gym.config import Preset, get_preset
from mcdpr_gym.envs import MAX_EPISODE_STEPS, core, fused
from mcdpr_gym.envs.backends import KinematicRobot
from mcdpr_gym.envs.mcdpr_v0 import scenario_goals
from mcdpr_gym.envs.render import topview
from mcdpr_gym.model import kernels
from mcdpr_gym.scenario import MAX_DIFFICULTY, Scenario, check_difficulty, generate_scenario


def _pool_arrays(scenarios: list[Scenario]) -> dict[str, np.ndarray]:
    """Stacked scenario arrays; obstacle lists are padded to one length with far, empty
    cylinders."""
    q = max(len(s.obstacles) for s in scenarios)
    far = np.array([1e6, 1e6, 0.0, 0.0])
    obstacles = np.stack([np.vstack([s.obstacles, np.tile(far, (q - len(s.obstacles), 1))])
                          for s in scenarios])
    goals = [scenario_goals(s) for s in scenarios]
    return {"obstacles": obstacles,
            "arena": np.stack([s.arena for s in scenarios]),
            "target": np.array([s.target_obstacle for s in scenarios]),
            "bases_start": np.stack([s.bases_start for s in scenarios]),
            "ee_start": np.stack([s.ee_start for s in scenarios]),
            "goal_bases": np.stack([g["bases"] for g in goals]),
            "goal_ee": np.stack([g["ee"] for g in goals])}


def _reset_mask(value: Any, n: int) -> np.ndarray | None:
    """``options['reset_mask']`` checked as Gymnasium's vector envs do: ``None`` or a bool
    array of shape ``(n,)`` with a True; ``ValueError`` otherwise."""
    if value is None:
        return None
    if not isinstance(value, np.ndarray) or value.dtype != np.bool_ or value.shape != (n,):
        raise ValueError(f"options['reset_mask']: expected a numpy bool array of shape ({n},), "
                         f"got {type(value).__name__} {getattr(value, 'dtype', '')} "
                         f"{getattr(value, 'shape', '')}")
    if not value.any():
        raise ValueError("options['reset_mask']: expected at least one True")
    return value.copy()


class MCDPRVectorEnv(VectorEnv):
    """``num_envs`` kinematic MCDPRs (see the module docstring)."""

    # an instance attribute in gymnasium's VectorEnv (render_fps is set in __init__)
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10,  # noqa: RUF012
                                "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, backend: str = "kinematic",
                 preset: str | Preset = "paper",
                 config: core.EnvConfig | dict[str, Any] | None = None,
                 goal_conditioned: bool = False, max_episode_steps: int = MAX_EPISODE_STEPS,
                 pool_size: int = 64, render_mode: str | None = None, width: int = 320,
                 height: int = 240, threads: int | None = None,
                 difficulty: int = MAX_DIFFICULTY) -> None:
        if backend != "kinematic":
            raise ValueError(f"backend = {backend!r}: the native vector env is kinematic only; "
                             "use gymnasium.make_vec(..., vectorization_mode='async') for PyBullet")
        for name, value, lo in (("num_envs", num_envs, 1), ("pool_size", pool_size, 1),
                                ("max_episode_steps", max_episode_steps, 1)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < lo:
                raise ValueError(f"{name} = {value!r}: expected an integer >= {lo}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode = {render_mode!r}: expected None or 'rgb_array'")
        self.num_envs, self.render_mode = int(num_envs), render_mode
        self.difficulty = check_difficulty(difficulty)
        self.preset = get_preset(preset) if isinstance(preset, str) else preset
        self.config = core.as_env_config(config)
        self.goal_conditioned = bool(goal_conditioned)
        self.max_episode_steps, self.pool_size = int(max_episode_steps), int(pool_size)
        self.width, self.height = int(width), int(height)
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config.control_dt)}
        self.single_action_space, self.single_observation_space = core.make_spaces(
            self.config, self.goal_conditioned)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.robot = KinematicRobot(self.num_envs, self.preset.robot, self.config)
        self._fused: fused.FusedKinematic | None = None
        if kernels.enabled():  # MCDPR_KERNELS=numpy: the NumPy reference
            self.threads = fused.resolve_threads(threads)
            fused.warm_up(self.threads > 1 and self.num_envs >= fused.PARALLEL_MIN_ENVS)
            self._fused = fused.FusedKinematic(self.num_envs, self.preset.robot,
                                               self.preset.constraints, self.config,
                                               self.goal_conditioned, self.threads)
        else:
            self.threads = 1
        self._pool: dict[str, np.ndarray] | None = None
        self.scenarios: list[Scenario] = []  # the pool, drawn at the first reset
        self._draw_from = 0  # restarts draw from scenarios[_draw_from:] (the current level's)

    def scenario_of(self, i: int) -> Scenario:
        """The scenario env ``i`` is running now."""
        return self.scenarios[int(self._scn[i])]

    # -- gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        """Reset every env, or with ``options={"reset_mask": mask}`` (Gymnasium's partial
        reset: a bool array ``(num_envs,)``) only those of ``mask``, each to a scenario of the
        pool; the others keep their state and observation."""
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
            raise ValueError(f"seed = {seed!r}: expected an integer or None; the native vector "
                             "env draws every env's scenarios from one generator, so it takes "
                             "one seed, not one per env")
        seed = None if seed is None else int(seed)  # gymnasium takes a Python int only
        options = dict(options or {})
        mask = _reset_mask(options.pop("reset_mask", None), self.num_envs)
        level = self.difficulty
        if "difficulty" in options:
            level = check_difficulty(options.pop("difficulty"), "options['difficulty']")
        if options:
            raise ValueError(f"options: the vector env takes only 'reset_mask' and "
                             f"'difficulty', got {sorted(map(str, options))}")
        changed, self.difficulty = level != self.difficulty, level
        if mask is not None:
            if changed:
                self._extend_pool()
            return self._partial_reset(mask)
        super().reset(seed=seed)
        if self._pool is None or seed is not None or changed:
            self.scenarios, self._draw_from = [], 0
            self._extend_pool()
        self._scn = np.zeros(self.num_envs, dtype=np.int64)
        self._steps = np.zeros(self.num_envs, dtype=int)
        self._prev_done = np.zeros(self.num_envs, dtype=bool)
        everyone = np.ones(self.num_envs, dtype=bool)
        self._restart(everyone)
        if self._fused is not None:
            self._fused.step(None, everyone)
            return self._fused_observation(), {"is_success": np.zeros(self.num_envs, dtype=bool)}
        self._evaluate()
        self._distance = self._goal_distance()
        self._phi0 = self._phi = self._potentials()
        obs = self._observation()
        return obs, {"is_success": np.zeros(self.num_envs, dtype=bool)}

    def set_difficulty(self, difficulty: int) -> None:
        """Draw the scenarios of the envs' next episodes at ``difficulty`` (0 … 3): a new pool
        of ``pool_size`` is appended, the running episodes keep theirs (what a curriculum
        calls); ``ValueError`` for another value."""
        level = check_difficulty(difficulty)
        if level != self.difficulty:
            self.difficulty = level
            if self._pool is not None:
                self._extend_pool()

    def _extend_pool(self) -> None:
        """Append ``pool_size`` scenarios of the current level; restarts draw from them."""
        level = None if self.difficulty == MAX_DIFFICULTY else self.difficulty
        self._draw_from = len(self.scenarios)
        self.scenarios += [generate_scenario(self.np_random, self.preset, difficulty=level)
                           for _ in range(self.pool_size)]
        self._pool = _pool_arrays(self.scenarios)
        if self._fused is not None:
            self._fused.set_pool(fused.pool_of(
                self.scenarios, [scenario_goals(s) for s in self.scenarios]))

    def _partial_reset(self, mask: np.ndarray) -> tuple[Any, dict[str, Any]]:
        if self._pool is None:
            raise RuntimeError("reset(options={'reset_mask': ...}) before reset(): call "
                               "env.reset() first")
        self._restart(mask)
        self._steps[mask] = 0
        self._prev_done[mask] = False
        if self._fused is not None:
            self._fused.step(None, mask, hold=True)
            obs = self._fused_observation()
        else:
            self._evaluate()
            self._distance = np.where(mask, self._goal_distance(), self._distance)
            phi = self._potentials()
            self._phi = np.where(mask[:, None], phi, self._phi)
            self._phi0 = np.where(mask[:, None], phi, self._phi0)
            obs = self._observation()
        return obs, {"is_success": np.zeros(self.num_envs, dtype=bool)}

    def step(self, actions: Any) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict]:
        if self._pool is None:
            raise RuntimeError("step() before reset(): call env.reset() first")
        a = core.check_action(actions, (self.num_envs,))
        if self._fused is not None:
            return self._step_fused(a)
        speed, turn, ee_vel = core.scale_action(a, self.preset.robot)
        self.robot.advance(speed, turn, ee_vel)
        restart = self._prev_done
        if restart.any():
            self._restart(restart)
        self._steps = np.where(restart, 0, self._steps + 1)
        self._evaluate()
        achieved, desired = self._goal_vectors()
        success = core.is_success(achieved, desired, self.config)
        end = core.ending(self._margins, self._state["tipped"], success)
        end[restart] = ""
        self._distance = self._goal_distance()
        phi = self._potentials()
        self._phi0 = np.where(restart[:, None], phi, self._phi0)
        phi_prev = np.where(restart[:, None], phi, self._phi)
        terms = core.reward_terms(phi_prev, phi, self._phi0, a, end)
        self._phi = phi
        if self.goal_conditioned:
            reward = self.compute_reward(achieved, desired, {"termination": end})
        else:
            reward = core.total_reward(terms, self.config).astype(np.float32)
        reward = np.where(restart, 0.0, reward).astype(np.float32)
        terminated = end != ""
        truncated = ~terminated & ~restart & (self._steps >= self.max_episode_steps)
        self._prev_done = terminated | truncated
        info = {"is_success": end == "success", "termination": end,
                "margins": self._margins, "reward_terms": terms}
        return self._observation(), reward, terminated, truncated, info

    def _step_fused(self, a: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict]:
        """:meth:`step` as one compiled call (:mod:`mcdpr_gym.envs.fused`)."""
        f = self._fused
        assert f is not None
        restart = self._prev_done
        if restart.any():
            self._restart(restart)
        f.step(a, restart)
        self._steps = np.where(restart, 0, self._steps + 1)
        b = f.batch
        terminated = b.end != 0
        truncated = ~terminated & ~restart & (self._steps >= self.max_episode_steps)
        self._prev_done = terminated | truncated
        info = {"is_success": b.end == fused.END_SUCCESS, "termination": f.endings(),
                "margins": f.margins(), "reward_terms": f.terms()}
        return (self._fused_observation(), b.reward.astype(np.float32), terminated, truncated,
                info)

    def _fused_observation(self) -> Any:
        b = self._fused.batch if self._fused is not None else None
        assert b is not None
        if not self.goal_conditioned:
            return b.obs.copy()
        return {"observation": b.obs.copy(), "achieved_goal": b.achieved.copy(),
                "desired_goal": b.desired.copy()}

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any
                       ) -> np.ndarray:
        """0 where the goals are reached, −1 elsewhere, −``EnvConfig.horizon`` where ``info``
        names a violation (as the single env)."""
        return core.goal_reward(np.asarray(achieved_goal), np.asarray(desired_goal), self.config,
                                info)

    def render(self) -> tuple[np.ndarray, ...] | None:
        """A top view of each env, as Gymnasium's vector envs return their frames."""
        if self.render_mode is None or self._pool is None:
            return None
        p = self._pool
        s = self._fused.state() if self._fused is not None else self._state
        return tuple(topview(p["arena"][k], p["obstacles"][k], int(p["target"][k]),
                             p["goal_bases"][k], s["bases"][i], s["ee"][i],
                             self.preset.robot.base_radius, self.width, self.height)
                     for i, k in enumerate(self._scn))

    # -- internals --------------------------------------------------------------------------
    def _restart(self, mask: np.ndarray) -> None:
        p = self._pool
        if p is None:
            raise RuntimeError("no scenario pool yet: call env.reset() first")
        idx = np.flatnonzero(mask)
        self._scn[idx] = self.np_random.integers(self._draw_from, len(self.scenarios),
                                                 size=len(idx))
        if self._fused is not None:
            self._fused.batch.scenario[idx] = self._scn[idx]
            return
        k = self._scn[idx]
        self.robot.place(idx, p["bases_start"][k], p["ee_start"][k])
        self._obstacles, self._arena = p["obstacles"][self._scn], p["arena"][self._scn]
        self._goals = {"bases": p["goal_bases"][self._scn], "ee": p["goal_ee"][self._scn]}

    def _evaluate(self) -> None:
        self._state = s = self.robot.state()
        p = self.preset
        self._margins = core.margins(s["bases"], s["ee"], s["cs"], p.robot, p.constraints,
                                     self._obstacles, self._arena)

    def _goal_distance(self) -> np.ndarray:
        s = self._state
        return core.goal_distance(s["bases"][..., :2], s["ee"], self._goals)

    def _potentials(self) -> np.ndarray:
        return core.potentials(self._goal_distance(), self._margins, self._state["gamma"],
                               self.config)

    def _goal_vectors(self) -> tuple[np.ndarray, np.ndarray]:
        return core.goal_vectors(self._state, self._goals)

    def _observation(self) -> Any:
        return core.observation(self._state, self._goals, self._obstacles, self.preset.robot,
                                self.config, self.goal_conditioned)
