"""Benchmark the environments: PyBullet real-time factor, one kinematic env's steps/s, the native
vector env's env-steps/s at several batch sizes, and PPO's training throughput on the native
vector env (SB3, through agents/sb3_vec.py; env steps per second, learning included).

Random actions in [-0.3, 0.3] (episodes last; ended ones are reset and the reset time counts),
the default EnvConfig (control period and physics rate are printed). Medians of ``--repeats``.
The kinematic envs run the fused, compiled step unless ``MCDPR_KERNELS=numpy``; the vector env
uses ``--threads`` numba threads (default: all; ``MCDPR_THREADS`` works too). Every core of the
process is used unless ``--one-core``.

    python scripts/bench_env.py                       # the issue's figures, about a minute
    python scripts/bench_env.py --vector-sizes 1,64,4096 --repeats 5 --ppo-sizes 1,64
    python scripts/bench_env.py --skip bullet,ppo --cold-compile
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

import gymnasium as gym
import numpy as np

import mcdpr_gym  # noqa: F401  (registers the envs)
from mcdpr_gym.cli import int_at_least, script_parser
from mcdpr_gym.envs.core import EnvConfig

KINEMATIC = "mcdpr_gym/MCDPRKinematic-v0"
SECTIONS = ("bullet", "kinematic", "vector", "ppo")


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


def _vector(n: int, steps: int, rng: np.random.Generator, threads: int | None
            ) -> tuple[float, float]:
    """Env-steps per second of a vector env of ``n``, and the process's CPU time per env-step
    [µs] (all threads; less sensitive than the rate to other processes on the cores)."""
    env = gym.make_vec(KINEMATIC, num_envs=n, vectorization_mode="vector_entry_point",
                       pool_size=16, threads=threads)
    env.reset(seed=0)
    actions = rng.uniform(-0.3, 0.3, (steps, n, 11)).astype(np.float32)
    env.step(actions[0])  # the first step of a size sets up numba's thread pool
    t0, c0 = time.perf_counter(), time.process_time()
    for a in actions:
        env.step(a)
    wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return n * steps / wall, 1e6 * cpu / (n * steps)


def _ppo(n: int, rollout: int, updates: int, threads: int | None) -> tuple[float, int]:
    """PPO's env steps per second on ``n`` native envs (collection and learning), with the
    YAML's hyperparameters but ``n_steps = rollout // n``; and the steps it ran."""
    from stable_baselines3 import PPO

    from agents.sb3_vec import make_native_vec_env
    from agents.train import load_hyperparams

    hp = load_hyperparams("ppo", KINEMATIC)
    for key in ("n_envs", "n_timesteps", "policy"):
        hp.pop(key, None)
    hp["n_steps"] = max(2, rollout // n)
    hp["batch_size"] = min(int(hp.get("batch_size", 64)), hp["n_steps"] * n)
    venv = make_native_vec_env(KINEMATIC, n, seed=0, pool_size=16, threads=threads)
    model = PPO("MlpPolicy", venv, seed=0, device="cpu", verbose=0, **hp)
    total = updates * hp["n_steps"] * n
    t0 = time.perf_counter()
    model.learn(total_timesteps=total)
    return model.num_timesteps / (time.perf_counter() - t0), model.num_timesteps


def _cold_compile() -> str:
    """Seconds to compile the fused step on an empty numba cache, in a fresh process."""
    code = ("import time; t = time.perf_counter(); from mcdpr_gym.envs import fused; "
            "fused.warm_up(parallel=True); print(f'{time.perf_counter() - t:.1f}')")
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, check=True)
    return out.stdout.strip()


def _sizes(text: str) -> list[int]:
    """An argparse ``type``: env counts ``"64,1024"``, each ≥ 1."""
    try:
        sizes = [int(s) for s in text.split(",") if s.strip()]
    except ValueError:
        sizes = []
    if not sizes or any(s < 1 for s in sizes):
        raise argparse.ArgumentTypeError(f"{text!r}: expected integers ≥ 1 separated by commas")
    return sizes


def main() -> None:
    ap = script_parser(__doc__)
    count = int_at_least(1)
    ap.add_argument("--bullet-steps", type=count, default=300, help="PyBullet env steps per run")
    ap.add_argument("--kinematic-steps", type=count, default=3000,
                    help="kinematic steps per run")
    ap.add_argument("--vector-sizes", type=_sizes, default="64,1024,4096",
                    help="vector env sizes, comma-separated")
    ap.add_argument("--vector-steps", type=count, default=20, help="batched steps per run")
    ap.add_argument("--ppo-sizes", type=_sizes, default="1,64,1024",
                    help="PPO env counts, comma-separated")
    ap.add_argument("--ppo-rollout", type=count, default=4096,
                    help="env steps per PPO rollout (n_steps = this // envs)")
    ap.add_argument("--ppo-updates", type=count, default=1, help="PPO rollouts+updates per size")
    ap.add_argument("--threads", type=count, default=None,
                    help="numba threads of the vector env (default: all)")
    ap.add_argument("--torch-threads", type=count, default=1,
                    help="torch's threads for PPO (1: no contention with the env's threads)")
    ap.add_argument("--repeats", type=count, default=3, help="runs per figure (median)")
    ap.add_argument("--one-core", action="store_true", help="pin the process to one core")
    ap.add_argument("--cold-compile", action="store_true",
                    help="also time the fused step's compilation on an empty numba cache")
    ap.add_argument("--skip", default="", help=f"sections to leave out: {', '.join(SECTIONS)}")
    args = ap.parse_args()
    skip = {s.strip() for s in args.skip.split(",") if s.strip()}
    if skip - set(SECTIONS):
        ap.error(f"--skip {args.skip!r}: expected some of {', '.join(SECTIONS)}")
    vector_sizes, ppo_sizes = args.vector_sizes, args.ppo_sizes
    if args.one_core and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    cfg = EnvConfig()
    rng = np.random.default_rng(0)
    from mcdpr_gym.envs import fused
    from mcdpr_gym.model import kernels

    path = "fused (numba)" if kernels.enabled() else "NumPy reference (MCDPR_KERNELS=numpy)"
    threads = fused.resolve_threads(args.threads) if kernels.enabled() else 1
    t_warm = fused.warm_up(parallel=True) if kernels.enabled() else 0.0
    print(f"control period {cfg.control_dt} s ({1 / cfg.control_dt:.0f} Hz), PyBullet physics "
          f"{cfg.physics_hz:.0f} Hz ({cfg.substeps} substeps per env step); {cores} core(s), "
          f"kinematic path {path}, vector env threads {threads}; median of {args.repeats}")
    if kernels.enabled():
        print(f"fused step loaded from numba's cache in {t_warm:.2f} s"
              + (f"; cold compile {_cold_compile()} s" if args.cold_compile else ""))
    if "bullet" not in skip:
        bullet = np.median([_single("mcdpr_gym/MCDPR-v0", args.bullet_steps, rng)
                            for _ in range(args.repeats)])
        print(f"PyBullet env (MCDPR-v0)       : {bullet:10,.0f} steps/s = "
              f"{bullet * cfg.control_dt:6.1f}x real time   [target >= 30x]")
    if "kinematic" not in skip:
        kin = np.median([_single(KINEMATIC, args.kinematic_steps, rng)
                         for _ in range(args.repeats)])
        print(f"kinematic env, one            : {kin:10,.0f} steps/s                 "
              "[target >= 10,000]")
    if "vector" not in skip:
        for n in vector_sizes:
            runs = [_vector(n, args.vector_steps, rng, args.threads) for _ in range(args.repeats)]
            rate, cpu = np.median([r for r, _ in runs]), np.median([c for _, c in runs])
            target = "   [target >= 500,000 at 4,096]" if n == 4096 else ""
            print(f"kinematic vector env, {n:>5}   : {rate:10,.0f} env-steps/s "
                  f"({cpu:.2f} µs CPU per env-step){target}")
    if "ppo" not in skip:
        import torch

        torch.set_num_threads(max(1, args.torch_threads))
        for n in ppo_sizes:
            rate, steps = _ppo(n, args.ppo_rollout, args.ppo_updates, args.threads)
            print(f"PPO training, {n:>5} envs      : {rate:10,.0f} env-steps/s "
                  f"(learning included; {steps} steps, torch threads {args.torch_threads})")


if __name__ == "__main__":
    main()
