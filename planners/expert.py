"""The planner as an expert policy for the environments: plan at reset, then track the plan
through the env's own action space.

:class:`PlanTracker` follows a :class:`~mcdpr_gym.plan.Plan`'s trajectory at the plan's own
timing (the planner timed it within ``RobotConfig``'s motion limits; there is no second
retiming). Each base's column (the base frame origin, ``d`` ahead of the wheel axle)
tracks its reference with ``u = ṗ_ref + K_BASE (p_ref − p)`` (``ṗ_ref``: the reference's mean
velocity over the coming env step), turned into the axle's speed and the turn rate by inverting
the point's differential-drive kinematics (``v = h·u``, ``ω = h⊥·u / d``); the end-effector is
commanded ``ṗ_ref + K_EE (p_ref − p)``.

Importing this module registers one expert per planner name with
:func:`mcdpr_gym.envs.experts.register_expert`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mcdpr_gym.config import Preset
from mcdpr_gym.envs.backends import axle_offset
from mcdpr_gym.envs.core import ACTION_DIM, EnvConfig
from mcdpr_gym.envs.experts import register_expert
from mcdpr_gym.plan import Plan
from mcdpr_gym.scenario import Scenario
from planners.collaborative import PlanOptions, check_max_iterations, plan_scenario
from planners.registry import PLANNERS
from planners.validity import ROBUST_SLACK

K_BASE = 2.0  # position gain of the bases [1/s]
K_EE = 2.0  # position gain of the end-effector [1/s]
WRENCH_SLACK_PHYSICS = 6.0  # eq. 7 slack of the expert's plans in PyBullet [N] (scenarios 0–9)


class PlanTracker:
    """Tracks ``plan`` (a successful one) in an env with settings ``cfg`` and ``preset``.

    The reference is the plan's own trajectory, at the plan's own timing (the planner timed it
    within ``RobotConfig``'s motion limits, :mod:`planners.timing`); the tracker only closes the
    loop on tracking errors. Actions are scaled by the robot's limits, as the env scales them.
    """

    def __init__(self, plan: Plan, preset: Preset, cfg: EnvConfig) -> None:
        tr = plan.trajectory
        t = np.asarray(tr["t"], dtype=float)
        if len(t) < 2:
            raise ValueError("plan.trajectory: expected at least two samples to track")
        self.cfg, self.robot, self.d = cfg, preset.robot, axle_offset(preset.robot)
        bases = np.asarray(tr["bases"], dtype=float).copy()
        bases[..., 2] = np.unwrap(bases[..., 2], axis=0)
        self.t = t - t[0]  # the plan's clock [s]
        self.bases, self.ee = bases, np.asarray(tr["ee"], dtype=float)

    @property
    def duration(self) -> float:
        """Length of the reference (the plan's duration) [s]."""
        return float(self.t[-1])

    def reference(self, t: float) -> tuple[np.ndarray, ...]:
        """Base poses ``(4, 3)``, their velocities ``(4, 3)``, end-effector position and
        velocity ``(3,)`` of the reference at time ``t`` [s] (held after the end)."""
        k = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.t) - 2))
        span = self.t[k + 1] - self.t[k]
        s = float(np.clip((t - self.t[k]) / span, 0.0, 1.0))
        moving = t < self.t[-1]
        b = self.bases[k] + s * (self.bases[k + 1] - self.bases[k])
        e = self.ee[k] + s * (self.ee[k + 1] - self.ee[k])
        db = (self.bases[k + 1] - self.bases[k]) / span * moving
        de = (self.ee[k + 1] - self.ee[k]) / span * moving
        return b, db, e, de

    def act(self, t: float, state: dict[str, Any]) -> np.ndarray:
        """The action ``(11,)`` in ``[-1, 1]`` for the env state at time ``t`` [s]."""
        b_ref, _, e_ref, _ = self.reference(t)
        dt = self.cfg.control_dt  # feed forward the reference's mean velocity over the step
        b_next, _, e_next, _ = self.reference(t + dt)
        db_ref, de_ref = (b_next - b_ref) / dt, (e_next - e_ref) / dt
        bases, ee = state["bases"], state["ee"]
        u = db_ref[:, :2] + K_BASE * (b_ref[:, :2] - bases[:, :2])  # column velocity [m/s]
        c, s = np.cos(bases[:, 2]), np.sin(bases[:, 2])
        v = c * u[:, 0] + s * u[:, 1]
        w = (-s * u[:, 0] + c * u[:, 1]) / self.d
        ve = de_ref + K_EE * (e_ref - ee)
        a = np.empty(ACTION_DIM)
        r = self.robot
        a[0:8:2], a[1:8:2] = v / r.max_base_speed, w / r.max_turn_rate
        a[8:] = ve / r.max_ee_speed
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def errors(self, t: float, state: dict[str, Any]) -> tuple[float, float]:
        """Tracking errors [m] at time ``t``: the worst base column and the end-effector."""
        b_ref, _, e_ref, _ = self.reference(t)
        base = np.linalg.norm(state["bases"][:, :2] - b_ref[:, :2], axis=-1).max()
        return float(base), float(np.linalg.norm(state["ee"] - e_ref))


class PlannerExpert:
    """Plans with ``planner`` at every reset (``time_limit`` [s]; ``max_iterations``, a work
    budget of RRT iterations, with a generous time limit makes the plan the same on a loaded
    machine), then tracks the plan.

    The plan is the planner's own, with the preset's robust margins (``PlannerConfig``'s
    ``tip_margin`` [N·m] and ``clearance`` [m], docs/planner.md "Robust margins") unless
    ``tip_margin`` / ``clearance`` are given, and ``wrench_slack`` [N] of wrench capacity kept
    at the waypoints (default :data:`WRENCH_SLACK_PHYSICS`). If planning fails, :attr:`plan`
    says why (``success = False``) and the expert stands still.
    """

    def __init__(self, planner: str = "adaptive-rrt", time_limit: float = 60.0,
                 clearance: float | None = None, wrench_slack: float | None = None,
                 tip_margin: float | None = None, max_iterations: int | None = None) -> None:
        if planner not in PLANNERS:
            raise ValueError(f"planner {planner!r}: unknown; expected one of {', '.join(PLANNERS)}")
        for name, value in (("time_limit", time_limit), ("clearance", clearance),
                            ("wrench_slack", wrench_slack), ("tip_margin", tip_margin)):
            if value is None and name != "time_limit":
                continue
            if isinstance(value, bool) or not (isinstance(value, (int, float))
                                               and np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} = {value!r}: expected a non-negative number")
        check_max_iterations(max_iterations)
        self.planner, self.time_limit = planner, float(time_limit)
        self.max_iterations = None if max_iterations is None else int(max_iterations)
        self.clearance, self.tip_margin = clearance, tip_margin
        self.wrench_slack = WRENCH_SLACK_PHYSICS if wrench_slack is None else float(wrench_slack)
        self.plan: Plan | None = None
        self.tracker: PlanTracker | None = None

    def reset(self, scenario: Scenario, preset: Preset, config: EnvConfig, seed: int,
              backend: str = "bullet") -> None:
        del backend  # one robot, one plan: the same margins in every backend
        slack = (*ROBUST_SLACK[:2], max(ROBUST_SLACK[2], self.wrench_slack))
        options = PlanOptions(slack=slack, tip_margin=self.tip_margin, clearance=self.clearance)
        self.plan = plan_scenario(scenario, self.planner, seed=seed, time_limit=self.time_limit,
                                  preset=preset, options=options,
                                  max_iterations=self.max_iterations)
        self.tracker = PlanTracker(self.plan, preset, config) if self.plan.success else None

    def act(self, t: float, state: dict[str, Any]) -> np.ndarray:
        if self.tracker is None:
            return np.zeros(ACTION_DIM, dtype=np.float32)
        return self.tracker.act(t, state)


def _factory(name: str):
    def make(**options: Any) -> PlannerExpert:
        return PlannerExpert(name, **options)
    return make


for _name in PLANNERS:
    register_expert(_name, _factory(_name))
