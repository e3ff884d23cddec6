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
from mcdpr_gym.envs.render import FRAME_LIMITS, MAX_EVERY, check_frame_size  # noqa: F401
from mcdpr_gym.io import atomic_target
from mcdpr_gym.plan import Plan
from mcdpr_gym.scenario import Scenario
from mcdpr_gym.sim.mcdpr import FB_LIMIT
from planners.expert import PlanTracker

VIDEO_SUFFIXES = (".gif", ".mp4")


def check_video_writer(video: str | Path) -> None:
    """``ValueError`` naming ``--video`` when the package that writes its format is missing:
    imageio (``.gif``), and imageio-ffmpeg besides for ``.mp4``; checked before the replay,
    which takes minutes, rather than when its frames are written."""
    import importlib.util

    need = [("imageio", "pip install 'mcdpr-gym[video]'")]
    if Path(video).suffix.lower() != ".gif":
        need.append(("imageio_ffmpeg", "pip install imageio-ffmpeg"))
    for module, fix in need:
        if importlib.util.find_spec(module) is None:
            raise ValueError(f"--video {video}: {module.replace('_', '-')} is not installed; "
                             f"{fix}")


SETTLE_S = 10.0  # time allowed after the reference ends to settle into the goal tolerance [s]


@dataclass
class ReplayResult:
    """Outcome of a replay; errors in metres, times in seconds."""

    termination: str  # "success", a constraint name, "tipping", or "time limit"
    sim_time: float
    base_errors: np.ndarray = field(repr=False)  # worst base per env step
    ee_errors: np.ndarray = field(repr=False)
    frames: int = 0
    cause: str = ""  # why a failed replay failed (:func:`failure_cause`); "" on success

    def summary(self) -> dict[str, float]:
        return {"base_max": float(self.base_errors.max(initial=0.0)),
                "base_mean": float(self.base_errors.mean()) if self.base_errors.size else 0.0,
                "ee_max": float(self.ee_errors.max(initial=0.0)),
                "ee_mean": float(self.ee_errors.mean()) if self.ee_errors.size else 0.0}


def replay_scenario(plan: Plan) -> Scenario:
    """The scenario the env replays ``plan`` on: the plan's, with a free end-effector goal
    (``ee_goal`` null) set to where the plan puts the end-effector last, since the env would
    otherwise take the goal formation's centre at the start height, which the plan never
    meant to reach (the replay then ended in its time limit)."""
    scn = plan.scenario
    if scn.ee_goal is not None or not len(plan.trajectory["t"]):
        return scn
    return Scenario.from_dict({**scn.to_dict(), "ee_goal": plan.trajectory["ee"][-1].tolist()})


def replay_plan(plan: Plan, backend: str = "bullet", video: str | Path | None = None,
                every: int = 3, width: int = 320, height: int = 240,
                progress: bool = True) -> ReplayResult:
    """Track ``plan`` in a fresh env on its scenario; write a video (every ``every``-th env
    step) when ``video`` is a ``.gif`` or ``.mp4`` path (imageio; written atomically)."""
    if not plan.success:
        raise ValueError("plan: not a successful plan (success = false); nothing to replay")
    if video is not None and Path(video).suffix.lower() not in VIDEO_SUFFIXES:
        raise ValueError(f"--video {video}: expected a {' or '.join(VIDEO_SUFFIXES)} file")
    if not (isinstance(every, int) and 1 <= every <= MAX_EVERY):
        raise ValueError(f"every = {every!r}: expected an integer in [1, {MAX_EVERY}]")
    check_frame_size(width, height)
    if video is not None:
        check_video_writer(video)
    env = MCDPREnv(backend=backend, render_mode="rgb_array" if video else None,
                   width=width, height=height)
    try:
        env.reset(seed=0, options={"scenario": replay_scenario(plan)})
        tracker = PlanTracker(plan, env.active_preset, env.config)
        steps = int(np.ceil((tracker.duration + SETTLE_S) / env.config.control_dt))
        base, ee, frames, end = [], [], [], "time limit"
        sim = getattr(getattr(env, "_robot", None), "sim", None)
        spikes: list[float] = []  # applied − feed-forward tensions, largest per env step [N]
        for k in tqdm(range(steps), desc="replay", unit="step", disable=not progress):
            if video and k % every == 0:
                frames.append(env.render())
            _, _, terminated, _, info = env.step(tracker.act(env.state["time"], env.state))
            b, e = tracker.errors(env.state["time"], env.state)
            base.append(b)
            ee.append(e)
            if sim is not None:
                spikes.append(float(np.max(np.abs(sim.tensions - sim.feedforward_tensions))))
            if terminated:
                end = info["termination"]
                break
        if video:
            frames.append(env.render())
            _write_video(Path(video), frames, fps=env.metadata["render_fps"] / every)
        result = ReplayResult(end, env.state["time"], np.array(base), np.array(ee), len(frames))
        if end != "success":
            result.cause = failure_cause(plan, tracker, result, np.array(spikes),
                                         env.config.control_dt)
        return result
    finally:
        env.close()


WINDOW_S = 1.0  # the causes are looked for in this last stretch before a failure [s]
ONSET_S = 0.5  # ... ending this long before it (a base tilts for ~0.3 s before it counts) [s]
TRACKING_LIMIT = 0.03  # a base tracking error above this is a "tracking error" [m]
SPIKE_LIMIT = 0.95 * FB_LIMIT  # the length feedback at its limit: a "tension spike" [N]
PLAN_TIP_LIMIT = 2.0  # the plan itself this close to tipping: "plan near tipping" [N·m]


def plan_tipping_margin(plan: Plan, t0: float, t1: float) -> float:
    """Smallest tipping margin [N·m] of the plan's own trajectory on ``[t0, t1]`` [s], with the
    inertial load of its accelerations: the largest ``m`` with every tipping moment below ``−m``
    for some tensions within their bounds in equilibrium (eq. 7,
    :func:`mcdpr_gym.model.statics.upright_tensions`)."""
    from mcdpr_gym.model.indices import cable_state
    from mcdpr_gym.model.statics import upright_tensions
    from mcdpr_gym.model.tipping import inertial_tipping_moments

    robot = plan.scenario.resolve().robot
    t = np.asarray(plan.trajectory["t"], dtype=float)
    B = np.asarray(plan.trajectory["bases"], dtype=float)
    P = np.asarray(plan.trajectory["ee"], dtype=float)
    idx = np.flatnonzero((t >= t0) & (t <= t1))
    if idx.size == 0:
        return float("inf")
    acc = np.gradient(np.gradient(B[..., :2], t, axis=0), t, axis=0)
    worst = float("inf")
    for k in idx:
        cs = cable_state(B[k], P[k], robot)
        c0 = cs.c0 + inertial_tipping_moments(B[k], acc[k], robot)
        worst = min(worst, upright_tensions(cs.u, c0, cs.C, robot, np.zeros(8), 1e3)[1])
    return worst


def failure_cause(plan: Plan, tracker: PlanTracker, result: ReplayResult, spikes: np.ndarray,
                  dt: float) -> str:
    """Why a replay failed, from its last :data:`WINDOW_S` seconds: "tracking error" (a base
    more than :data:`TRACKING_LIMIT` off its reference), "plan near tipping" (the plan itself
    within :data:`PLAN_TIP_LIMIT` of tipping), "tension spike" (the cable controller's length
    feedback at its limit, :data:`SPIKE_LIMIT`), else "dynamics" (tipping
    with the plan, the tracking and the tensions in order: the bases' own dynamics, wheel slip)
    or "grazing" (a collision with the tracking in order: the plan left too little room)."""
    n = max(round(WINDOW_S / dt), 1)
    lead = max(round(ONSET_S / dt), 0)  # a tipping base leaves its track: look before that
    if result.termination == "time limit":
        return "did not settle"
    before = result.base_errors[: max(len(result.base_errors) - lead, 1)]
    if before[-n:].max(initial=0.0) > TRACKING_LIMIT:
        return "tracking error"
    if result.termination != "tipping":
        return "grazing"
    t1 = result.sim_time
    if plan_tipping_margin(plan, t1 - WINDOW_S, t1) < PLAN_TIP_LIMIT:
        return "plan near tipping"
    if spikes.size and spikes[-n:].max() > SPIKE_LIMIT:
        return "tension spike"
    return "dynamics"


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
