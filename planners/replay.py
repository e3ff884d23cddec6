"""Replay a plan file in an environment (PyBullet by default) with the plan tracker, measuring
how closely the robot follows it, and optionally film it.

Tracking errors are distances [m] between the simulated and the retimed reference positions at
every env step: of each base's column (the worst base counts) and of the end-effector; the paper
reports max 2.8 cm (bases) and 4.1 cm (end-effector) in CoppeliaSim.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from mcdpr_gym.envs.mcdpr_v0 import MCDPREnv
from mcdpr_gym.io import atomic_target
from mcdpr_gym.plan import Plan
from planners.expert import PlanTracker

VIDEO_SUFFIXES = (".gif", ".mp4")
SETTLE_S = 10.0  # time allowed after the reference ends to settle into the goal tolerance [s]


@dataclass
class ReplayResult:
    """Outcome of a replay; errors in metres, times in seconds."""

    termination: str  # "success", a constraint name, "tipping", or "time limit"
    sim_time: float
    base_errors: np.ndarray = field(repr=False)  # worst base per env step
    ee_errors: np.ndarray = field(repr=False)
    frames: int = 0

    def summary(self) -> dict[str, float]:
        return {"base_max": float(self.base_errors.max(initial=0.0)),
                "base_mean": float(self.base_errors.mean()) if self.base_errors.size else 0.0,
                "ee_max": float(self.ee_errors.max(initial=0.0)),
                "ee_mean": float(self.ee_errors.mean()) if self.ee_errors.size else 0.0}


def replay_plan(plan: Plan, backend: str = "bullet", video: str | Path | None = None,
                every: int = 3, width: int = 320, height: int = 240,
                progress: bool = True) -> ReplayResult:
    """Track ``plan`` in a fresh env on its scenario; write a video (every ``every``-th env
    step) when ``video`` is a ``.gif`` or ``.mp4`` path (imageio; written atomically)."""
    if not plan.success:
        raise ValueError("plan: not a successful plan (success = false); nothing to replay")
    if video is not None and Path(video).suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(f"--video {video}: expected a {' or '.join(VIDEO_SUFFIXES)} file")
    if not (isinstance(every, int) and every >= 1):
        raise ValueError(f"every = {every!r}: expected an integer >= 1")
    env = MCDPREnv(backend=backend, render_mode="rgb_array" if video else None,
                   width=width, height=height)
    try:
        env.reset(seed=0, options={"scenario": plan.scenario})
        tracker = PlanTracker(plan, env.active_preset, env.config)
        steps = int(np.ceil((tracker.duration + SETTLE_S) / env.config.control_dt))
        base, ee, frames, end = [], [], [], "time limit"
        for k in tqdm(range(steps), desc="replay", unit="step", disable=not progress):
            if video and k % every == 0:
                frames.append(env.render())
            _, _, terminated, _, info = env.step(tracker.act(env.state["time"], env.state))
            b, e = tracker.errors(env.state["time"], env.state)
            base.append(b)
            ee.append(e)
            if terminated:
                end = info["termination"]
                break
        if video:
            frames.append(env.render())
            _write_video(Path(video), frames, fps=env.metadata["render_fps"] / every)
        return ReplayResult(end, env.state["time"], np.array(base), np.array(ee), len(frames))
    finally:
        env.close()


def _write_video(path: Path, frames: list[Any], fps: float) -> None:  # imageio: ArrayLike
    try:
        import imageio.v2 as imageio
    except ModuleNotFoundError:
        raise ValueError("--video: imageio is not installed; pip install 'mcdpr-gym[video]'"
                         ) from None
    with atomic_target(path) as tmp:
        if path.suffix.lower() == ".gif":
            imageio.mimsave(tmp, frames, format="GIF", duration=1000.0 / fps, loop=0)
        else:
            imageio.mimsave(tmp, frames, format="FFMPEG", fps=fps)
