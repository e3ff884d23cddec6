"""Gymnasium environments, registered when ``mcdpr_gym`` is imported.

``ENV_IDS`` lists every id; each has ``max_episode_steps`` set here (a ``TimeLimit``).
The kinematic ids also have a native vector env: ``gymnasium.make_vec(ID, num_envs=N)``
(``vectorization_mode="vector_entry_point"``) steps all N in one compiled call (the fused
step of :mod:`mcdpr_gym.envs.step_kernels`; ``MCDPR_KERNELS=numpy``: one batched NumPy call).
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

MAX_EPISODE_STEPS = 3000  # 300 s at the default control period of 0.1 s
_ENTRY = "mcdpr_gym.envs.mcdpr_v0:MCDPREnv"
_GOAL_ENTRY = "mcdpr_gym.envs.mcdpr_v0:MCDPRGoalEnv"
_VECTOR = "mcdpr_gym.envs.vector:MCDPRVectorEnv"

# id -> constructor keyword arguments
_SPECS: dict[str, dict[str, object]] = {
    "mcdpr_gym/MCDPR-v0": {"backend": "bullet"},
    "mcdpr_gym/MCDPRGoal-v0": {"backend": "bullet", "goal_conditioned": True},
    "mcdpr_gym/MCDPRKinematic-v0": {"backend": "kinematic"},
    "mcdpr_gym/MCDPRGoalKinematic-v0": {"backend": "kinematic", "goal_conditioned": True},
}
ENV_IDS: tuple[str, ...] = tuple(_SPECS)


def register_envs() -> None:
    """Register every id of :data:`ENV_IDS` (idempotent)."""
    for env_id, kwargs in _SPECS.items():
        if env_id in registry:
            continue
        vector = _VECTOR if kwargs["backend"] == "kinematic" else None
        entry = _GOAL_ENTRY if kwargs.get("goal_conditioned") else _ENTRY
        register(id=env_id, entry_point=entry, max_episode_steps=MAX_EPISODE_STEPS,
                 kwargs=dict(kwargs), vector_entry_point=vector)


def check_env_id(env_id: str, flag: str = "--env") -> str:
    """``env_id`` if gymnasium has it registered (ours or any other); ``ValueError`` naming
    ``flag`` otherwise."""
    from gymnasium import error, spec

    try:
        spec(env_id)
    except error.Error:
        raise ValueError(f"{flag} {env_id!r}: not a registered env id, e.g. "
                         "mcdpr_gym/MCDPRKinematic-v0") from None
    return env_id


register_envs()
