"""Expert demonstrations: the planner expert rolled out in an environment, stored as a Minari
dataset.

Each episode resets the env on the paper scenario of one seed (``options={"scenario_seed": s}``,
also the reset seed, so the dataset's episode seeds are the scenario seeds), plans with the
expert and follows ``env.unwrapped.expert_action()`` to the end. Per step the infos carry
``expert_success`` (did the planner find a plan), ``plan_time_s``, ``plan_nodes`` and
``scenario_seed`` (constant over the episode): failed expert episodes are kept and flagged, not
dropped. Datasets live under ``$MINARI_DATASETS_PATH`` (Minari's default otherwise) and are created
and loaded offline.
"""

from __future__ import annotations

import warnings
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

DEFAULT_ENV = "mcdpr_gym/MCDPRKinematic-v0"


@dataclass(frozen=True)
class DemoStats:
    """What a demonstration run produced."""

    dataset_id: str
    episodes: int
    expert_successes: int  # episodes whose planner found a plan
    goal_reached: int  # episodes that ended in success
    steps: int


def _episode(env: Any, seed: int) -> tuple[Any, bool, bool]:
    """One expert episode on the scenario of ``seed`` as a Minari ``EpisodeBuffer``."""
    from minari.data_collector import EpisodeBuffer

    obs, _ = env.reset(seed=seed, options={"scenario_seed": seed})
    expert = env.unwrapped.expert
    plan = expert.plan
    meta = {"expert_success": bool(plan.success),
            "plan_time_s": float(plan.timing.get("planning_time_s", np.nan)),
            "plan_nodes": int(plan.stats.get("nodes") or 0), "scenario_seed": int(seed)}
    observations, actions, rewards, terms, truncs = [obs], [], [], [], []
    reached = False
    while True:
        a = env.unwrapped.expert_action()
        obs, r, term, trunc, info = env.step(a)
        observations.append(obs)
        actions.append(a)
        rewards.append(float(r))
        terms.append(bool(term))
        truncs.append(bool(trunc))
        if term or trunc or not plan.success:
            reached = info["termination"] == "success"
            if not (term or trunc):  # no plan: stop after one standing-still step, truncated
                truncs[-1] = True
            break
    n = len(observations)
    infos = {k: np.full(n, v) for k, v in meta.items()}
    buf = EpisodeBuffer(id=None, seed=int(seed), observations=np.stack(observations),
                        actions=np.stack(actions), rewards=rewards, terminations=terms,
                        truncations=truncs, infos=infos)
    return buf, bool(plan.success), reached


def collect_demos(dataset_id: str, seeds: Iterable[int], env_id: str = DEFAULT_ENV,
                  planner: str = "adaptive-rrt", expert_options: dict[str, Any] | None = None,
                  progress: bool = True) -> DemoStats:
    """Roll the ``planner`` expert on the scenarios of ``seeds`` in ``env_id`` and write the
    Minari dataset ``dataset_id`` (e.g. ``mcdpr/paper/expert-v0``; an existing id is refused)."""
    import gymnasium as gym
    import minari
    from tqdm import tqdm

    import mcdpr_gym  # noqa: F401  (registers the envs)

    if dataset_id in minari.list_local_datasets():
        raise ValueError(f"dataset {dataset_id!r}: already exists; delete it first "
                         f"(minari.delete_dataset({dataset_id!r}))")
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds: expected at least one scenario seed")
    env = gym.make(env_id, expert=planner, expert_options=expert_options or {})
    buffers, planned, reached = [], 0, 0
    for seed in tqdm(seeds, desc="demos", unit="episode", disable=not progress):
        buf, ok, done = _episode(env, seed)
        buffers.append(buf)
        planned += ok
        reached += done
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*author_email.*")
        minari.create_dataset_from_buffers(
            dataset_id=dataset_id, buffer=buffers, env=env_id, eval_env=env_id,
            algorithm_name=f"{planner}-expert", author="mcdpr-gym (agents.demos)",
            code_permalink="agents/demos.py",
            description=f"The {planner} planner expert in {env_id} on paper scenarios "
                        f"{seeds[0]}..{seeds[-1]} ({len(seeds)} episodes); infos flag episodes "
                        "without a plan (expert_success = False).",
            data_format="hdf5")
    env.close()
    return DemoStats(dataset_id, len(seeds), planned, reached,
                     sum(len(b.rewards) for b in buffers))
