"""Benchmark the environments on one core: PyBullet real-time factor, kinematic steps/s, and
the native vector env's env-steps/s at several batch sizes.

Random actions in [-0.3, 0.3] (episodes last; ended ones are reset and the reset time counts),
the default EnvConfig (control period and physics rate are printed). Medians of ``--repeats``.

    python scripts/bench_env.py                       # the issue's three figures
    python scripts/bench_env.py --vector-sizes 1,64,4096 --repeats 5
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np

import mcdpr_gym  # noqa: F401  (registers the envs)
from mcdpr_gym.envs.core import EnvConfig


def _single(env_id: str, steps: int, rng: np.random.Generator) -> float:
    """Env steps per second of one env over ``steps`` steps (resets included)."""
    env = gym.make(env_id)
    env.reset(seed=0)
    actions = rng.uniform(-0.3, 0.3, (steps, 11)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    rate = steps / (time.perf_counter() - t0)
    env.close()
    return rate


def _vector(n: int, steps: int, rng: np.random.Generator) -> float:
    env = gym.make_vec("mcdpr_gym/MCDPRKinematic-v0", num_envs=n,
                       vectorization_mode="vector_entry_point", pool_size=16)
    env.reset(seed=0)
    actions = rng.uniform(-0.3, 0.3, (steps, n, 11)).astype(np.float32)
    t0 = time.perf_counter()
    for a in actions:
        env.step(a)
    return n * steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bullet-steps", type=int, default=300, help="PyBullet env steps per run")
    ap.add_argument("--kinematic-steps", type=int, default=1000, help="kinematic steps per run")
    ap.add_argument("--vector-sizes", default="64,4096", help="vector env sizes, comma-separated")
    ap.add_argument("--vector-steps", type=int, default=20, help="batched steps per run")
    ap.add_argument("--repeats", type=int, default=3, help="runs per figure (median)")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    cfg = EnvConfig()
    rng = np.random.default_rng(0)
    print(f"control period {cfg.control_dt} s ({1 / cfg.control_dt:.0f} Hz), PyBullet physics "
          f"{cfg.physics_hz:.0f} Hz ({cfg.substeps} substeps per env step), one core, "
          f"median of {args.repeats}")
    bullet = np.median([_single("mcdpr_gym/MCDPR-v0", args.bullet_steps, rng)
                        for _ in range(args.repeats)])
    print(f"PyBullet env (MCDPR-v0)       : {bullet:10,.0f} steps/s = "
          f"{bullet * cfg.control_dt:6.1f}x real time   [target >= 40x]")
    kin = np.median([_single("mcdpr_gym/MCDPRKinematic-v0", args.kinematic_steps, rng)
                     for _ in range(args.repeats)])
    print(f"kinematic env, one            : {kin:10,.0f} steps/s                 "
          "[target >= 10,000]")
    for n in (int(s) for s in args.vector_sizes.split(",")):
        rate = np.median([_vector(n, args.vector_steps, rng) for _ in range(args.repeats)])
        target = "   [target >= 500,000 at 4,096]" if n == 4096 else ""
        print(f"kinematic vector env, {n:>5}   : {rate:10,.0f} env-steps/s{target}")


if __name__ == "__main__":
    main()
