"""stable-baselines3 on a native Gymnasium vector env: :class:`NativeVecEnv` wraps a
``gymnasium.vector.VectorEnv`` with NEXT_STEP autoreset (such as
:class:`mcdpr_gym.envs.vector.MCDPRVectorEnv`, thousands of envs in one compiled call) as SB3's
``VecEnv``, so that PPO, SAC and HER train on it without a Python process or object per env.

SB3's conventions, and how they are met:

* ``step_wait()`` returns ``(obs, rewards float32 (N,), dones bool (N,), infos: list of N
  dicts)`` with ``dones = terminated | truncated``;
* an env that is done is reset at once (SB3's autoreset): its row of ``obs`` is the new
  episode's first observation, the last one is ``infos[i]["terminal_observation"]``, and
  ``infos[i]["TimeLimit.truncated"]`` says whether the time limit (not the task) ended it
  (PPO bootstraps from the terminal value then). The reset is the native env's partial reset,
  ``reset(options={"reset_mask": dones})``, which leaves the other envs as they are, so the
  native env's own NEXT_STEP reset never happens;
* a finished episode's info also has ``is_success`` (EvalCallback's success rate) and the native
  env's ``termination``; the infos of envs that go on are empty (building N dicts of the native
  info every step would cost more than the step);
* ``seed(s)`` seeds the next ``reset()`` with ``s`` (the native env derives every env's stream
  from one seed); ``env_method`` calls the native env's method once per index (HER calls
  ``compute_reward`` with ``indices=[0]``).

Wrap it in SB3's ``VecMonitor`` for episode returns and lengths (``make_native_vec_env`` does).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs

__all__ = ["NativeVecEnv", "has_native_vector_env", "make_native_vec_env"]


def has_native_vector_env(env_id: str) -> bool:
    """Whether ``env_id`` is registered with a ``vector_entry_point`` (the kinematic envs)."""
    import mcdpr_gym  # noqa: F401  (registers the envs)

    spec = gym.spec(env_id)
    return spec.vector_entry_point is not None


def make_native_vec_env(env_id: str, num_envs: int, seed: int | None = None,
                        **kwargs: Any) -> VecMonitor:
    """``VecMonitor(NativeVecEnv(gym.make_vec(env_id, num_envs, "vector_entry_point",
    **kwargs)))``, seeded with ``seed`` for its first reset; ``ValueError`` naming ``env_id``
    when it has no native vector env."""
    if not has_native_vector_env(env_id):
        raise ValueError(f"env_id = {env_id!r}: it has no native vector env (only the kinematic "
                         "envs do); use SB3's make_vec_env for it")
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        **kwargs)
    vec = NativeVecEnv(venv)
    if seed is not None:
        vec.seed(seed)
    return VecMonitor(vec)


class NativeVecEnv(VecEnv):
    """SB3's ``VecEnv`` over a native Gymnasium ``VectorEnv`` (see the module docstring)."""

    def __init__(self, env: gym.vector.VectorEnv) -> None:
        mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        if mode != AutoresetMode.NEXT_STEP:
            raise ValueError(f"env: expected a vector env with NEXT_STEP autoreset, got {mode}")
        self.env = env
        self._actions: np.ndarray | None = None
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)

    # -- VecEnv API -------------------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        obs, _ = self.env.reset(seed=self._seeds[0])
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[VecEnvObs, np.ndarray, np.ndarray, list[dict[str, Any]]]:
        if self._actions is None:
            raise RuntimeError("step_wait() before step_async(): call step(actions)")
        obs, reward, terminated, truncated, info = self.env.step(self._actions)
        self._actions = None
        dones = np.asarray(terminated | truncated, dtype=bool)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            new_obs, _ = self.env.reset(options={"reset_mask": dones})
            for i in np.flatnonzero(dones):
                infos[i] = self._final_info(obs, info, int(i), bool(terminated[i]))
            obs = _rows_replaced(obs, new_obs, dones)
        return obs, np.asarray(reward, dtype=np.float32), dones, infos

    def close(self) -> None:
        self.env.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self.env, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self.env, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        method = getattr(self.env, method_name)
        return [method(*method_args, **method_kwargs) for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None
                       ) -> list[bool]:
        return [False for _ in self._get_indices(indices)]  # no per-env Gymnasium wrappers

    def get_images(self) -> Sequence[np.ndarray | None]:
        frames: Any = self.env.render()
        return list(frames) if frames is not None else [None] * self.num_envs

    # -- internals --------------------------------------------------------------------------
    @staticmethod
    def _final_info(obs: VecEnvObs, info: dict[str, Any], i: int, terminated: bool
                    ) -> dict[str, Any]:
        out: dict[str, Any] = {"terminal_observation": _row(obs, i),
                               "TimeLimit.truncated": not terminated}
        for key in ("is_success", "termination"):
            if key in info:
                value = info[key][i]
                out[key] = bool(value) if key == "is_success" else value
        return out


def _row(obs: VecEnvObs, i: int) -> Any:
    """Env ``i``'s observation (a copy), of an array or a dict of arrays."""
    if isinstance(obs, dict):
        return {k: np.array(v[i]) for k, v in obs.items()}
    return np.array(obs[i])  # type: ignore[index]


def _rows_replaced(obs: VecEnvObs, new: VecEnvObs, mask: np.ndarray) -> VecEnvObs:
    """``obs`` with the rows of ``mask`` taken from ``new``."""
    if isinstance(obs, dict) and isinstance(new, dict):
        return {k: np.where(_column(mask, v), new[k], v) for k, v in obs.items()}
    assert isinstance(obs, np.ndarray) and isinstance(new, np.ndarray)
    return np.where(_column(mask, obs), new, obs)


def _column(mask: np.ndarray, like: np.ndarray) -> np.ndarray:
    return mask.reshape(mask.shape + (1,) * (np.ndim(like) - 1))

