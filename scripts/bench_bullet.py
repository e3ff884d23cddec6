"""Benchmark the PyBullet env (MCDPR-v0) against bare PyBullet stepping of the same world.

In one run, alternating, ``--repeats`` times (medians reported):

* **env**: ``gym.make("mcdpr_gym/MCDPR-v0")`` stepped with random actions in [-0.3, 0.3] for
  ``--steps`` env steps (ended episodes are reset and the reset counts);
* **bare**: the same bodies (an ``MCDPRSim`` of the env's first scenario: four bases, the cube,
  the obstacles) driven by the same actions, the wheel motors set once per env step (no ramp),
  then ``substeps`` calls of ``stepSimulation``: no cables, no Python between physics steps.
  (Driving matters: a world at rest steps 2–3× faster.) The cube is held where it starts
  (static): with no cables it would fall onto the ground, and its contacts made the bare world
  dearer to step than the env's own physics (0.34 ms more per env step), a flattering ratio.
  Its rate is given in env steps per second (``substeps`` physics steps each), so that
  ``env / bare`` is the share of the time that the physics gets.

Prints steps/s, times real time (the control period is ``EnvConfig.control_dt``) and the ratio,
against the issue's targets (≥ 30× real time, ≥ 0.8× bare), then where an env step's time goes:
the feed-forward, the cable forces of the physics steps, the wheel ramp, the state read-out and
the rest (the env's own reward, margins, observation and info code, Gymnasium's wrappers), timed
inside one more run. Runs on one core (``--all-cores``: wherever the OS puts it; on a shared
machine pinning to one core can cost more than it saves). ``--physics-hz`` overrides
``EnvConfig.physics_hz``; ``--kernels numpy`` measures the NumPy reference path
(``MCDPR_KERNELS=numpy``).

    python scripts/bench_bullet.py                      # 120 Hz, compiled kernels
    python scripts/bench_bullet.py --physics-hz 60 --steps 200 --repeats 5
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

import gymnasium as gym
import numpy as np

import mcdpr_gym  # noqa: F401  (registers the envs)
from mcdpr_gym.cli import int_at_least, script_parser
from mcdpr_gym.envs.core import EnvConfig

TARGET_REALTIME = 30.0  # × real time
TARGET_RATIO = 0.8  # env / bare


def env_rate(env: Any, actions: np.ndarray) -> float:
    """Env steps per second over ``actions (steps, 11)`` (resets included)."""
    t0 = time.perf_counter()
    for a in actions:
        _, _, term, trunc, _ = env.step(a)
        if term or trunc:
            env.reset()
    return len(actions) / (time.perf_counter() - t0)


def bare_rate(sim: Any, actions: np.ndarray, substeps: int) -> float:
    """Env-step equivalents per second of ``sim``'s world stepped bare: per env step the wheel
    motors get the action's speeds at once (no ramp), then ``substeps`` physics steps."""
    robot = sim.robot
    t0 = time.perf_counter()
    for a in actions:
        sim.drive(a[0:8:2] * robot.max_base_speed, a[1:8:2] * robot.max_turn_rate, ramp=False)
        sim.world.step(substeps)
    return len(actions) / (time.perf_counter() - t0)


class _Timed:
    """Wraps ``obj.name`` (an instance attribute shadowing the method) to add up its time."""

    def __init__(self, obj: Any, name: str) -> None:
        self.obj, self.name, self.seconds = obj, name, 0.0
        inner = getattr(obj, name)

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return inner(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - t0

        setattr(obj, name, timed)

    def remove(self) -> None:
        delattr(self.obj, self.name)


def _actions(rng: np.random.Generator, steps: int) -> np.ndarray:
    return rng.uniform(-0.3, 0.3, (steps, 11)).astype(np.float32)


def breakdown(env: Any, steps: int, rng: np.random.Generator) -> list[tuple[str, float]]:
    """Where an env step's time goes [µs per env step], timed inside ``steps`` random-action
    steps (the parts nest: physics steps and cable forces are inside the robot's advance)."""
    robot = env.unwrapped._robot
    sim = robot.sim
    cfg = env.unwrapped.config
    forces = "_cable_forces_compiled" if os.environ.get("MCDPR_KERNELS") != "numpy" \
        else "_cable_forces_numpy"
    timers = {"feed-forward": _Timed(sim, "feedforward"),
              f"cable forces ({cfg.substeps} physics steps)": _Timed(sim, forces),
              f"wheel ramp ({cfg.substeps} physics steps)": _Timed(sim, "_ramp_wheels"),
              f"physics ({cfg.substeps} stepSimulation)": _Timed(sim.world, "step"),
              "state read-out (BulletRobot.state)": _Timed(robot, "state")}
    t0 = time.perf_counter()
    env_rate(env, _actions(rng, steps))
    total = time.perf_counter() - t0
    for timer in timers.values():
        timer.remove()
    parts = [(name, 1e6 * timer.seconds / steps) for name, timer in timers.items()]
    parts.append(("the rest: reward, margins, observation, info, wrappers",
                  1e6 * total / steps - sum(us for _, us in parts)))
    parts.append(("total", 1e6 * total / steps))
    return parts


def measure(cfg: EnvConfig, steps: int = 300, repeats: int = 3, seed: int = 0,
            parts: bool = True) -> dict[str, Any]:
    """The env's and bare PyBullet's rates [env steps/s] (medians of ``repeats`` alternating
    runs of ``steps`` env steps), the env's × real time and ratio to bare, and with ``parts`` the
    time per part of an env step [µs] (:func:`breakdown`). What ``scripts/bench_env.py`` can
    call; the kernels are those of ``MCDPR_KERNELS``."""
    from mcdpr_gym.sim.mcdpr import MCDPRSim

    env = gym.make("mcdpr_gym/MCDPR-v0", config=cfg)
    env.reset(seed=seed)
    u: Any = env.unwrapped
    bare = MCDPRSim(u.scenario, u.active_preset.robot, timestep=1.0 / cfg.physics_hz)
    try:
        rng = np.random.default_rng(seed)
        bare.world.hold("ee")
        bare.step(np.asarray(u.scenario.ee_start, dtype=float), cfg.substeps)
        env_rate(env, _actions(rng, 20))  # load the kernels from the cache
        envs, bares = [], []
        for _ in range(repeats):
            actions = _actions(rng, steps)
            envs.append(env_rate(env, actions))
            bares.append(bare_rate(bare, actions, cfg.substeps))
        e, b = float(np.median(envs)), float(np.median(bares))
        return {"env": e, "bare": b, "realtime": e * cfg.control_dt, "ratio": e / b,
                "parts": breakdown(env, steps, rng) if parts else []}
    finally:
        bare.close()
        env.close()


def main() -> None:
    ap = script_parser(__doc__, epilog=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=300, help="env steps per run (default 300)")
    ap.add_argument("--repeats", type=int, default=3, help="runs of each, median (default 3)")
    ap.add_argument("--physics-hz", type=float, default=None,
                    help="physics rate [Hz] (default: EnvConfig's)")
    ap.add_argument("--kernels", choices=("numba", "numpy"), default="numba",
                    help="compiled kernels or the NumPy reference (MCDPR_KERNELS)")
    ap.add_argument("--all-cores", action="store_true", help="do not pin to one core")
    ap.add_argument("--seed", type=int_at_least(0), default=0,
                    help="seed of the env and the actions")
    args = ap.parse_args()
    if args.steps < 1 or args.repeats < 1:
        ap.error("--steps and --repeats: expected positive integers")
    os.environ["MCDPR_KERNELS"] = args.kernels
    if hasattr(os, "sched_setaffinity") and not args.all_cores:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    try:
        cfg = EnvConfig() if args.physics_hz is None else EnvConfig(physics_hz=args.physics_hz)
    except ValueError as exc:
        ap.error(str(exc))
    r = measure(cfg, args.steps, args.repeats, args.seed)
    cores = "all cores" if args.all_cores else "one core"
    print(f"physics {cfg.physics_hz:g} Hz ({cfg.substeps} physics steps per env step of "
          f"{cfg.control_dt} s), kernels: {args.kernels}, {cores}, median of {args.repeats} "
          f"runs of {args.steps} env steps")
    print(f"bare PyBullet, same bodies : {r['bare']:8,.0f} env steps/s = "
          f"{r['bare'] * cfg.control_dt:6.1f}x real time")
    print(f"MCDPR-v0 env               : {r['env']:8,.0f} env steps/s = {r['realtime']:6.1f}x "
          f"real time   [target >= {TARGET_REALTIME:g}x]")
    print(f"env / bare                 : {r['ratio']:8.2f}   [target >= {TARGET_RATIO}]")
    print("one env step, by part [µs]:")
    for name, us in r["parts"]:
        print(f"  {name:<56} {us:8.0f}")


if __name__ == "__main__":
    main()
