"""The planner as an expert policy for the environments: plan at reset, then track the plan
through the env's own action space.

:class:`PlanTracker` follows a :class:`~mcdpr_gym.plan.Plan`'s trajectory, slowed down segment by
segment so that no base, turn or end-effector speed of the reference exceeds
:data:`SPEED_SHARE` of the env's limits and no speed changes faster than :data:`ACCEL`
(:func:`retime`). Each base's column (the base frame origin, ``d`` ahead of the wheel axle)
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
from mcdpr_gym.scenario import Scenario, scenario_problems
from planners.collaborative import PlanOptions, plan_scenario
from planners.registry import PLANNERS
from planners.validity import ROBUST_SLACK

SPEED_SHARE = 0.8  # share of each speed limit the retimed reference may use [-]
ACCEL = (0.2, 0.5, 0.5)  # reference accelerations: bases [m/s²], turns [rad/s²], cube [m/s²]
K_BASE = 2.0  # position gain of the bases [1/s]
K_EE = 2.0  # position gain of the end-effector [1/s]
# planning margins of the expert in PyBullet, chosen on scenarios 0–9 (scripts/check_expert.py):
# tip margins of 8 and 15 N·m gave 4/6 and 7/10 successes, 25 no plan for scenario 6; bases
# 0.03 or 0.08 m fatter gave 7/10 and 3/10 with longer paths, so no clearance. Kinematic: none.
PHYSICS_MARGINS = {"clearance": 0.0, "wrench_slack": 6.0, "tip_margin": 15.0}  # m, N, N·m
NO_MARGINS = {"clearance": 0.0, "wrench_slack": 0.0, "tip_margin": 0.0}


def _rates(T: np.ndarray, bases: np.ndarray, ee: np.ndarray) -> tuple[np.ndarray, ...]:
    """Per segment: base velocities ``(K, 4, 2)`` [m/s], turn rates ``(K, 4)`` [rad/s],
    end-effector velocities ``(K, 3)`` [m/s] for segment durations ``T (K,)`` [s]."""
    v = np.diff(bases[..., :2], axis=0) / T[:, None, None]
    w = np.diff(bases[..., 2], axis=0) / T[:, None]
    return v, w, np.diff(ee, axis=0) / T[:, None]


def retime(dt: np.ndarray, bases: np.ndarray, ee: np.ndarray, cfg: EnvConfig) -> np.ndarray:
    """Segment durations [s] for a path sampled at ``dt (K,)``: each segment as slow as
    :data:`SPEED_SHARE` of the env's speed limits needs, then neighbours stretched until no
    velocity changes faster than :data:`ACCEL` (bases [m/s²], turns [rad/s²], end-effector
    [m/s²]) between segments (a quasi-static robot: accelerating a tall base tips it)."""
    v, w, ve = _rates(dt, bases, ee)
    T = dt * np.maximum.reduce([
        np.ones(len(dt)), np.linalg.norm(v, axis=-1).max(axis=1) / (SPEED_SHARE * cfg.max_speed),
        np.abs(w).max(axis=1) / (SPEED_SHARE * cfg.max_turn),
        np.abs(ve).max(axis=1) / (SPEED_SHARE * cfg.max_ee_speed)])
    for _ in range(200):
        v, w, ve = _rates(T, bases, ee)
        gap = 0.5 * (T[1:] + T[:-1])
        need = np.maximum.reduce([
            np.linalg.norm(np.diff(v, axis=0), axis=-1).max(axis=1) / (ACCEL[0] * gap),
            np.abs(np.diff(w, axis=0)).max(axis=1) / (ACCEL[1] * gap),
            np.abs(np.diff(ve, axis=0)).max(axis=1) / (ACCEL[2] * gap)])
        bad = need > 1.0 + 1e-9
        if not bad.any():
            break
        grow = np.ones(len(T))
        f = np.where(bad, np.minimum(np.sqrt(need), 1.5), 1.0)
        np.maximum.at(grow, np.arange(len(f)), f)
        np.maximum.at(grow, np.arange(1, len(f) + 1), f)
        T = T * grow
    return T


class PlanTracker:
    """Tracks ``plan`` (a successful one) in an env with settings ``cfg`` and ``preset``."""

    def __init__(self, plan: Plan, preset: Preset, cfg: EnvConfig) -> None:
        tr = plan.trajectory
        t = np.asarray(tr["t"], dtype=float)
        if len(t) < 2:
            raise ValueError("plan.trajectory: expected at least two samples to track")
        self.cfg, self.d = cfg, axle_offset(preset.robot)
        bases = np.asarray(tr["bases"], dtype=float).copy()
        bases[..., 2] = np.unwrap(bases[..., 2], axis=0)
        ee = np.asarray(tr["ee"], dtype=float)
        T = retime(np.diff(t), bases, ee, cfg)
        self.t = np.concatenate([[0.0], np.cumsum(T)])  # the retimed reference's clock [s]
        self.scale = self.t[-1] / (t[-1] - t[0])  # overall slow-down [-]
        self.bases, self.ee = bases, ee

    @property
    def duration(self) -> float:
        """Length of the retimed reference [s]."""
        return float(self.t[-1])

    def reference(self, t: float) -> tuple[np.ndarray, ...]:
        """Base poses ``(4, 3)``, their velocities ``(4, 3)``, end-effector position and
        velocity ``(3,)`` of the retimed reference at time ``t`` [s] (held after the end)."""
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
        a[0:8:2], a[1:8:2] = v / self.cfg.max_speed, w / self.cfg.max_turn
        a[8:] = ve / self.cfg.max_ee_speed
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def errors(self, t: float, state: dict[str, Any]) -> tuple[float, float]:
        """Tracking errors [m] at time ``t``: the worst base column and the end-effector."""
        b_ref, _, e_ref, _ = self.reference(t)
        base = np.linalg.norm(state["bases"][:, :2] - b_ref[:, :2], axis=-1).max()
        return float(base), float(np.linalg.norm(state["ee"] - e_ref))


def margin_preset(preset: Preset, clearance: float) -> Preset:
    """``preset`` with the base radius ``r_m`` grown by ``clearance`` [m] and the base
    separation ``L_m`` by twice that: a plan for it keeps that much room for the bases' tracking
    errors. (The cable clearance ``L_c`` stays: at the goal the cube sits just above the target
    obstacle, and a larger ``L_c`` makes every paper scenario's goal infeasible.)"""
    params = preset.to_params()
    return preset.with_params({"r_m": params["r_m"] + clearance,
                               "L_m": params["L_m"] + 2 * clearance})


class PlannerExpert:
    """Plans with ``planner`` at every reset (``time_limit`` [s]), then tracks the plan.

    A plan executed in physics needs room for tracking errors and dynamic loads, which the
    paper's constraints (strict feasibility) do not leave: in PyBullet (by default, see
    :data:`PHYSICS_MARGINS`; the kinematic backend tracks exactly and gets none) the expert
    plans with the bases ``clearance`` [m] fatter (:func:`margin_preset`), keeps every base
    ``tip_margin`` [N·m] from tipping (accelerating a base at 0.3 m/s² alone costs 4.3 N·m, and
    a base near its tipping edge loses traction) and ``wrench_slack`` [N] of wrench capacity at
    the waypoints (the planner's default is 3 N). Where the scenario's start or goals are
    infeasible for the fatter robot it tries half and a quarter of ``clearance``, then none. If
    planning fails, :attr:`plan` says why (``success = False``) and the expert stands still.
    """

    def __init__(self, planner: str = "adaptive-rrt", time_limit: float = 60.0,
                 clearance: float | None = None, wrench_slack: float | None = None,
                 tip_margin: float | None = None) -> None:
        if planner not in PLANNERS:
            raise ValueError(f"planner {planner!r}: unknown; expected one of {', '.join(PLANNERS)}")
        for name, value in (("time_limit", time_limit), ("clearance", clearance),
                            ("wrench_slack", wrench_slack), ("tip_margin", tip_margin)):
            if value is None and name != "time_limit":
                continue
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value >= 0):
                raise ValueError(f"{name} = {value!r}: expected a non-negative number")
        self.planner, self.time_limit = planner, float(time_limit)
        self.margins = {"clearance": clearance, "wrench_slack": wrench_slack,
                        "tip_margin": tip_margin}
        self.plan: Plan | None = None
        self.tracker: PlanTracker | None = None

    def margins_for(self, backend: str) -> dict[str, float]:
        """The planning margins used in ``backend``: those given, else :data:`PHYSICS_MARGINS`
        for PyBullet and none for the kinematic backend (it tracks exactly)."""
        auto = PHYSICS_MARGINS if backend == "bullet" else NO_MARGINS
        return {k: auto[k] if v is None else float(v) for k, v in self.margins.items()}

    def reset(self, scenario: Scenario, preset: Preset, config: EnvConfig, seed: int,
              backend: str = "bullet") -> None:
        m = self.margins_for(backend)
        slack = (*ROBUST_SLACK[:2], max(ROBUST_SLACK[2], m["wrench_slack"]))
        options = PlanOptions(slack=slack, tip_margin=m["tip_margin"])
        planning = preset
        for share in (1.0, 0.5, 0.25):  # as fat as the scenario's start and goals allow
            fat = margin_preset(preset, share * m["clearance"])
            if not scenario_problems(scenario, fat):
                planning = fat
                break
        self.plan = plan_scenario(scenario, self.planner, seed=seed, time_limit=self.time_limit,
                                  preset=planning, options=options)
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
