"""The worked example of docs/env.md ("Reward"): the returns of three policies on one fixed
scenario of the kinematic env, with the reward of ``EnvConfig`` (dense) and, with ``--goal``,
of the goal-conditioned twin (sparse): the expert, standing still, and a crash.

* expert — the planner expert (``expert="adaptive-rrt"``) until the episode ends;
* stand still — the zero action until the time limit (the "survive" policy);
* crash — every base full speed ahead until a violation ends the episode.

    python scripts/reward_examples.py --scenario-seed 0
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np

import mcdpr_gym  # noqa: F401  (registers the envs)
from mcdpr_gym.cli import check_seed, int_at_least, script_parser

IDS = {False: "mcdpr_gym/MCDPRKinematic-v0", True: "mcdpr_gym/MCDPRGoalKinematic-v0"}


def stand_still(env: Any) -> np.ndarray:
    return np.zeros(11, dtype=np.float32)


def crash(env: Any) -> np.ndarray:
    a = np.zeros(11, dtype=np.float32)
    a[0:8:2] = 1.0  # every base full speed ahead
    return a


def expert(env: Any) -> np.ndarray:
    return env.unwrapped.expert_action()


POLICIES: dict[str, Callable[[Any], np.ndarray]] = {
    "expert": expert, "stand still": stand_still, "crash": crash}


def episode(policy: str, scenario_seed: int, goal: bool = False) -> dict[str, Any]:
    """One episode of ``policy`` on scenario ``scenario_seed``: its return, length and end."""
    kwargs = {"expert": "adaptive-rrt"} if policy == "expert" else {}
    env = gym.make(IDS[goal], **kwargs)
    env.reset(seed=0, options={"scenario_seed": scenario_seed})
    total, steps, end = 0.0, 0, "time limit"
    while True:
        _, reward, terminated, truncated, info = env.step(POLICIES[policy](env))
        total, steps = total + float(reward), steps + 1
        if terminated or truncated:
            end = info["termination"] or "time limit"
            break
    env.close()
    return {"policy": policy, "return": total, "steps": steps, "end": end}


def main(argv: list[str] | None = None) -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--scenario-seed", type=int_at_least(0), default=0,
                    help="the fixed scenario's seed")
    ap.add_argument("--goal", action="store_true", help="the goal-conditioned (sparse) reward")
    args = ap.parse_args(argv)
    try:
        check_seed(args.scenario_seed, "--scenario-seed")
    except ValueError as exc:
        ap.error(str(exc))
    print(f"| policy | return | steps | end |  ({IDS[args.goal]}, scenario_seed "
          f"{args.scenario_seed})")
    print("|---|---|---|---|")
    for name in POLICIES:
        r = episode(name, args.scenario_seed, args.goal)
        print(f"| {r['policy']} | {r['return']:.2f} | {r['steps']} | {r['end']} |")


if __name__ == "__main__":
    main()
