"""What every MCDPR environment shares: its settings, actions, observations, reward and episode
end, as pure NumPy functions batched over a leading axis (one env, or a vector of envs).

Units: metres, seconds, radians, newtons. The robot part (bases, cables, physics or kinematics)
lives in the backends; the task part (goals, reward, success) lives here.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from gymnasium import spaces

from mcdpr_gym.config import ConstraintConfig, RobotConfig
from mcdpr_gym.model.collision import box_cylinder_distance, segment_cylinder_distance
from mcdpr_gym.model.constraints import (
    arena_margin,
    base_separation_margin,
    cable_length_margin,
)
from mcdpr_gym.model.geometry import anchor_points
from mcdpr_gym.model.indices import CableState
from mcdpr_gym.model.kinematics import gamma_k, jacobian
from mcdpr_gym.model.tipping import gamma_s

N_BASES = 4
ACTION_DIM = 2 * N_BASES + 3  # (speed, turn) per base, then the end-effector velocity
# where a collision margin ends an episode, in the order it is tested
COLLISIONS = ("base_separation", "base_obstacle", "cable_obstacle", "arena")
# endings that are violations (every ending but success)
VIOLATIONS = ("tipping", *COLLISIONS, "cable_length")
REWARD_TERMS = ("progress", "margin", "gamma", "effort", "collision", "tipping", "success")
SHAPED_TERMS = ("progress", "margin", "gamma")  # Φ-differences, the potentials of potentials()
OBS_LIMIT = 1.0e3  # observation bounds (every value is clipped to ±this; metres, m/s, …)
MARGIN_CUTOFF = 0.5  # cable–obstacle distances beyond L_c + this are lower bounds [m]


def _default_weights() -> dict[str, float]:
    return {"progress": 1.0, "margin": 0.5, "gamma": 1.0, "effort": 0.01,
            "collision": 10.0, "tipping": 10.0, "success": 10.0}


@dataclass(frozen=True)
class EnvConfig:
    """Settings of the MCDPR environments (our choices; the paper has no environment).

    ``weights`` has one entry per reward term of :data:`REWARD_TERMS` (the reward is
    ``Σ weights[k] · terms[k]``).
    """

    control_dt: float = 0.1  # time per env step [s]
    physics_hz: float = 120.0  # PyBullet rate [Hz]; a multiple of 1 / control_dt; above 100 Hz the
    # cube's cable loop is stable in every geometry (docs/env.md, "The cable loop's stability")
    goal_tolerance: float = 0.3  # a base is at its goal within this distance [m] (r_gc)
    ee_goal_tolerance: float = 0.1  # the end-effector is at its goal within this [m]
    tip_angle_deg: float = 10.0  # PyBullet: a base tilted more than this has tipped [deg]
    margin_band: float = 0.1  # the margin potential penalises margins below this [m]
    gamma_ref: float = 1.0  # the gamma potential penalises γ_k + γ_s below this [-]
    horizon: int = 3000  # goal-conditioned: a violation costs this many −1 steps [steps]
    n_near: int = 2  # nearest obstacles observed per base
    weights: dict[str, float] = field(default_factory=_default_weights)

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name in ("weights", "n_near", "horizon"):
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) \
                    or v <= 0:
                raise ValueError(f"EnvConfig.{f.name} = {v!r}: expected a positive number")
        ratio = self.physics_hz * self.control_dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"EnvConfig.physics_hz = {self.physics_hz!r}, control_dt = "
                             f"{self.control_dt!r}: expected physics_hz · control_dt to be a "
                             "positive integer (physics steps per env step)")
        for name in ("n_near", "horizon"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"EnvConfig.{name} = {v!r}: expected an integer >= 1")
        if not isinstance(self.weights, Mapping) or any(
                isinstance(w, bool) or not isinstance(w, (int, float)) or not np.isfinite(w)
                for w in self.weights.values()):
            raise ValueError(f"EnvConfig.weights = {self.weights!r}: expected a dict of finite "
                             "numbers, one per reward term")
        if set(self.weights) != set(REWARD_TERMS):
            raise ValueError(f"EnvConfig.weights: expected exactly the keys "
                             f"{', '.join(REWARD_TERMS)}; got {', '.join(sorted(self.weights))}")

    @property
    def substeps(self) -> int:
        """Physics steps per env step."""
        return round(self.physics_hz * self.control_dt)

    def obs_dim(self, goal_conditioned: bool = False) -> int:
        """Length of the flat observation (:func:`observe`)."""
        per_base = 6 + 3 * self.n_near + (0 if goal_conditioned else 2)
        return N_BASES * per_base + 6 + (0 if goal_conditioned else 3) + 8 + 2


def as_env_config(value: Any) -> EnvConfig:
    """``config=`` of an env: ``None`` (the defaults), an :class:`EnvConfig`, or a dict of its
    fields (what ``gymnasium.make(id, config={...})`` passes); ``ValueError`` otherwise."""
    if value is None:
        return EnvConfig()
    if isinstance(value, EnvConfig):
        return value
    if isinstance(value, Mapping):
        known = {f.name for f in fields(EnvConfig)}
        unknown = sorted(str(k) for k in value if k not in known)
        if unknown:
            raise ValueError(f"config: unknown keys {unknown}; expected some of "
                             f"{', '.join(sorted(known))}")
        return EnvConfig(**value)
    raise ValueError(f"config: expected an EnvConfig or a dict of its fields, got "
                     f"{type(value).__name__}")


# -- actions ------------------------------------------------------------------------------


def make_spaces(cfg: EnvConfig, goal_conditioned: bool) -> tuple[spaces.Box, spaces.Space]:
    """``(action_space, observation_space)`` of one env."""
    action = spaces.Box(-1.0, 1.0, (ACTION_DIM,), np.float32)
    flat = spaces.Box(-OBS_LIMIT, OBS_LIMIT, (cfg.obs_dim(goal_conditioned),), np.float32)
    if not goal_conditioned:
        return action, flat
    goal = spaces.Box(-OBS_LIMIT, OBS_LIMIT, (11,), np.float32)
    return action, spaces.Dict({"observation": flat, "achieved_goal": goal,
                                "desired_goal": goal})


def check_action(action: np.ndarray, lead: tuple[int, ...] = ()) -> np.ndarray:
    """The action as a float array of shape ``lead + (11,)``; ``ValueError`` when it has
    another shape, is not finite or leaves ``[-1, 1]``."""
    if isinstance(action, (Mapping, str, bytes)):
        raise ValueError(f"action: expected an array of shape {lead + (ACTION_DIM,)}, got a "
                         f"{type(action).__name__}")
    try:
        a = np.asarray(action, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"action: expected an array of {lead + (ACTION_DIM,)} numbers, got "
                         f"{type(action).__name__} ({exc})") from None
    if a.shape != lead + (ACTION_DIM,):
        raise ValueError(f"action: expected shape {lead + (ACTION_DIM,)}, got {a.shape}")
    if not np.abs(a).max(initial=0.0) <= 1.0 + 1e-6:  # one pass; NaN fails it too
        if not np.all(np.isfinite(a)):
            raise ValueError("action: expected finite values, got NaN or inf")
        raise ValueError(f"action: expected values in [-1, 1], got {a.min():.3g} … {a.max():.3g}")
    return np.clip(a, -1.0, 1.0)


def scale_action(a: np.ndarray, robot: RobotConfig) -> tuple[np.ndarray, ...]:
    """``(speed (..., 4) [m/s], turn (..., 4) [rad/s], ee_velocity (..., 3) [m/s])``: action ±1
    is the robot's limit (``RobotConfig.max_base_speed``, ``max_turn_rate``, ``max_ee_speed``
    per axis), the one set of motion limits the planner times its plans with."""
    return (a[..., 0:8:2] * robot.max_base_speed, a[..., 1:8:2] * robot.max_turn_rate,
            a[..., 8:11] * robot.max_ee_speed)


# -- observations -------------------------------------------------------------------------


def nearest_obstacles(bases: np.ndarray, obstacles: np.ndarray, r_m: float, k: int
                      ) -> np.ndarray:
    """For each base, its ``k`` nearest obstacles as ``(dx, dy, clearance)`` [m], shape
    ``(..., 4, k, 3)``; clearance is the distance between the base's and the obstacle's safety
    circles. Missing obstacles (fewer than ``k``) read as far away: ``(0, 0, 10)``."""
    obstacles = np.asarray(obstacles, dtype=float)
    lead = bases.shape[:-2]
    out = np.zeros(lead + (N_BASES, k, 3))
    out[..., 2] = 10.0
    if obstacles.shape[-2] == 0:
        return out
    d = obstacles[..., None, :, :2] - bases[..., :, None, :2]  # (..., 4, Q, 2)
    clear = np.hypot(d[..., 0], d[..., 1]) - obstacles[..., None, :, 2] - r_m
    n = min(k, clear.shape[-1])
    idx = np.argsort(clear, axis=-1)[..., :n]
    out[..., :n, :2] = np.take_along_axis(d, idx[..., None], axis=-2)
    out[..., :n, 2] = np.take_along_axis(clear, idx, axis=-1)
    return out


def observe(state: dict[str, np.ndarray], goals: dict[str, np.ndarray], near: np.ndarray,
            robot: RobotConfig, goal_conditioned: bool = False) -> np.ndarray:
    """The flat float32 observation, shape ``(..., EnvConfig.obs_dim)``.

    Per base j (repeated for the four bases): ``x, y`` [m], ``cos θ, sin θ``, forward speed
    [m/s], turn rate [rad/s], (goal − position) ``dx, dy`` [m] (not in the goal-conditioned
    variant), the ``n_near`` nearest obstacles ``(dx, dy, clearance)`` [m]; then the
    end-effector position and velocity [m, m/s], (goal − position) [m] (not goal-conditioned),
    the eight tensions divided by ``t_max``, and γ_k, γ_s.
    """
    bases, lead = state["bases"], state["bases"].shape[:-2]
    per_base = [bases[..., :2], np.cos(bases[..., 2:3]), np.sin(bases[..., 2:3]),
                state["base_speeds"]]
    if not goal_conditioned:
        per_base.append(goals["bases"] - bases[..., :2])
    per_base.append(near.reshape(lead + (N_BASES, -1)))
    parts = [np.concatenate(per_base, axis=-1).reshape(lead + (-1,)),
             state["ee"], state["ee_velocity"]]
    if not goal_conditioned:
        parts.append(goals["ee"] - state["ee"])
    parts += [state["tensions"] / robot.t_max, state["gamma"]]
    return np.clip(np.concatenate(parts, axis=-1), -OBS_LIMIT, OBS_LIMIT).astype(np.float32)


def flat_goal(bases_xy: np.ndarray, ee: np.ndarray) -> np.ndarray:
    """The 11-vector of goals (float32): the four bases' x, y then the end-effector position
    [m], shape ``(..., 11)``."""
    lead = bases_xy.shape[:-2]
    flat = np.concatenate([bases_xy.reshape(lead + (8,)), ee], axis=-1)
    return np.clip(flat, -OBS_LIMIT, OBS_LIMIT).astype(np.float32)


def goal_vectors(state: dict[str, np.ndarray], goals: dict[str, np.ndarray]
                 ) -> tuple[np.ndarray, np.ndarray]:
    """``(achieved, desired)`` goal vectors of :func:`flat_goal`."""
    return (flat_goal(state["bases"][..., :2], state["ee"]),
            flat_goal(goals["bases"], goals["ee"]))


def observation(state: dict[str, np.ndarray], goals: dict[str, np.ndarray],
                obstacles: np.ndarray, robot: RobotConfig, cfg: EnvConfig,
                goal_conditioned: bool) -> Any:
    """The env's observation: :func:`observe`'s array, or for the goal-conditioned variant the
    dict ``observation / achieved_goal / desired_goal``."""
    near = nearest_obstacles(state["bases"], obstacles, robot.base_radius, cfg.n_near)
    obs = observe(state, goals, near, robot, goal_conditioned)
    if not goal_conditioned:
        return obs
    achieved, desired = goal_vectors(state, goals)
    return {"observation": obs, "achieved_goal": achieved, "desired_goal": desired}


def indices(cs: CableState, robot: RobotConfig) -> np.ndarray:
    """``(γ_k, γ_s)`` of the cable states, shape ``(..., 2)``."""
    return np.stack([gamma_k(jacobian(cs.u)), gamma_s(cs.c0, cs.C, robot.t_min, robot.t_max)],
                    axis=-1)


def margins(bases: np.ndarray, P: np.ndarray, cs: CableState, robot: RobotConfig,
            limits: ConstraintConfig, obstacles: np.ndarray, arena: np.ndarray
            ) -> dict[str, np.ndarray]:
    """The worst margin [m] of each per-state constraint (eq. 2, 3, 5, 6, arena; docs/model.md,
    *Constraints*),
    shape ``(...)`` each, for base poses ``(..., 4, 3)``, end-effector positions ``(..., 3)``,
    obstacles ``(Q, 4)`` and arena ``(4,)`` shared or ``(..., Q, 4)``, ``(..., 4)`` per state.
    Eq. 5 is exact within ``L_c +`` :data:`MARGIN_CUTOFF` [m], a lower bound beyond."""
    obs = np.asarray(obstacles, dtype=float)
    lead = bases.shape[:-2]
    out = {
        "base_separation": base_separation_margin(bases, limits.L_m).min(axis=-1),
        "arena": arena_margin(bases, arena, robot.base_radius).min(axis=-1),
        "cable_length": cable_length_margin(cs.length, limits.l_min, limits.l_max).min(axis=-1),
    }
    if obs.shape[-2] == 0:
        return {**out, "base_obstacle": np.full(lead, np.inf), "cable_obstacle":
                np.full(lead, np.inf)}
    d = bases[..., :, None, :2] - obs[..., None, :, :2]  # (..., 4, Q, 2)
    clear = np.sqrt(np.sum(d * d, axis=-1)) - robot.base_radius - obs[..., None, :, 2]
    B = anchor_points(P, robot.anchors)  # (..., 8, 3)
    d_cab = segment_cylinder_distance(B[..., :, None, :], cs.a[..., :, None, :],
                                      obs[..., None, :, :], cutoff=limits.L_c + MARGIN_CUTOFF)
    d_box = box_cylinder_distance(P[..., None, :], 0.5 * robot.ee_size, obs)
    out["base_obstacle"] = clear.reshape(lead + (-1,)).min(axis=-1)
    out["cable_obstacle"] = np.minimum(d_cab.reshape(lead + (-1,)).min(axis=-1),
                                       d_box.min(axis=-1)) - limits.L_c
    return out


# -- reward and episode end ---------------------------------------------------------------


def goal_distance(bases_xy: np.ndarray, ee: np.ndarray, goals: dict[str, np.ndarray]
                  ) -> np.ndarray:
    """Σ_j ‖m_j − g_j‖ + ‖P − P_goal‖ [m], shape ``(...)``."""
    d = np.linalg.norm(bases_xy - goals["bases"], axis=-1).sum(axis=-1)
    return d + np.linalg.norm(ee - goals["ee"], axis=-1)


def is_success(achieved: np.ndarray, desired: np.ndarray, cfg: EnvConfig) -> np.ndarray:
    """Goals reached? ``achieved``/``desired`` are ``(..., 11)``: the four bases' x, y then
    the end-effector position [m]."""
    base = np.linalg.norm((achieved[..., :8] - desired[..., :8]).reshape(
        achieved.shape[:-1] + (N_BASES, 2)), axis=-1)
    ee = np.linalg.norm(achieved[..., 8:] - desired[..., 8:], axis=-1)
    return np.all(base < cfg.goal_tolerance, axis=-1) & (ee < cfg.ee_goal_tolerance)


def goal_reward(achieved: np.ndarray, desired: np.ndarray, cfg: EnvConfig,
                info: Any = None) -> np.ndarray:
    """The goal-conditioned envs' sparse reward (float32): 0 where :func:`is_success`, else −1;
    −``cfg.horizon`` where ``info`` (a dict, or a sequence / array of dicts over the leading
    axis, as HER passes them) says the step ended in a violation: ending early by a violation
    costs more than the −1 steps of a whole episode of trying."""
    r = np.where(is_success(achieved, desired, cfg), 0.0, -1.0)
    bad = violation_of(info, r.shape)
    return np.where(bad, -float(cfg.horizon), r).astype(np.float32)


def violation_of(info: Any, shape: tuple[int, ...]) -> np.ndarray:
    """Bool ``shape``: did ``info["termination"]`` (one dict, or dicts over the leading axis)
    name a violation of :data:`VIOLATIONS`? False where there is no such info."""
    if info is None:
        return np.zeros(shape, dtype=bool)
    if isinstance(info, Mapping):
        end = info.get("termination", "")
        if isinstance(end, np.ndarray):  # the vector env's info: one array of names
            return np.broadcast_to(np.isin(end, VIOLATIONS), shape).copy()
        return np.full(shape, end in VIOLATIONS, dtype=bool)
    flat = [isinstance(d, Mapping) and d.get("termination", "") in VIOLATIONS
            for d in np.asarray(info, dtype=object).reshape(-1)]
    return np.asarray(flat, dtype=bool).reshape(shape)


def ending(margin: Mapping[str, np.ndarray | float], tipped: np.ndarray, success: np.ndarray
           ) -> np.ndarray:
    """Why each episode ends, ``(...)`` of str: "" (it goes on), "tipping", a collision name
    of :data:`COLLISIONS`, "cable_length" or "success" (the first that applies, in this order)."""
    out = np.full(np.shape(tipped), "", dtype=object)
    out = np.where(success, "success", out)
    out = np.where(margin["cable_length"] < 0.0, "cable_length", out)
    for name in reversed(COLLISIONS):
        out = np.where(margin[name] <= 0.0, name, out)
    return np.where(tipped, "tipping", out)


def potentials(distance: np.ndarray | float, margin: Mapping[str, np.ndarray | float],
               gamma: np.ndarray, cfg: EnvConfig) -> np.ndarray:
    """The shaping potentials Φ of :data:`SHAPED_TERMS`, shape ``(..., 3)``, each ≤ 0:

    * progress: ``−goal_distance`` [m];
    * margin: ``−Σ clip(1 − margin / margin_band, 0, 1)`` over the margins, in ``[−5, 0]``;
    * gamma: ``min(γ_k + γ_s, gamma_ref) − gamma_ref``, in ``[−gamma_ref, 0]``.
    """
    m = np.stack([margin[k] for k in (*COLLISIONS, "cable_length")], axis=-1)
    pen = np.clip(1.0 - m / cfg.margin_band, 0.0, 1.0).sum(axis=-1)
    g = np.minimum(np.asarray(gamma).sum(axis=-1), cfg.gamma_ref) - cfg.gamma_ref
    return np.stack(np.broadcast_arrays(-np.asarray(distance, dtype=float), -pen, g), axis=-1)


def reward_terms(phi_prev: np.ndarray, phi: np.ndarray, phi_start: np.ndarray,
                 action: np.ndarray, end: np.ndarray) -> dict[str, np.ndarray]:
    """The named reward terms, each ``(...)`` (the reward is ``Σ weights[k] · terms[k]``):

    * progress, margin, gamma: potential-based shaping (Ng et al. 1999, undiscounted)
      ``Φ(s') − Φ(s)`` of :func:`potentials` (``phi_prev``, ``phi``: ``(..., 3)``), so an
      episode's sum is ``Φ(s_T) − Φ(s_0)``; when the step ends in a violation the end state's
      potential is the start's, ``Φ(s_T) := Φ(s_0)`` (``phi_start``), so a crash keeps none of
      the shaping it collected (a sum of 0);
    * effort: ``−mean(a²)``;
    * collision: −1 when the episode ends in a collision or a cable length (eq. 2, 3, 5, 6,
      arena); tipping: −1 when a base tips; success: +1 when it ends so.

    No term pays for time alive: standing still earns 0 per step.
    """
    bad = np.isin(end, VIOLATIONS)[..., None]
    delta = np.where(bad, phi_start, phi) - phi_prev
    return {
        "progress": delta[..., 0],
        "margin": delta[..., 1],
        "gamma": delta[..., 2],
        "effort": -np.mean(action**2, axis=-1),
        "collision": -np.isin(end, (*COLLISIONS, "cable_length")).astype(float),
        "tipping": -(end == "tipping").astype(float),
        "success": (end == "success").astype(float),
    }


def total_reward(terms: dict[str, np.ndarray], cfg: EnvConfig) -> np.ndarray:
    """``Σ weights[k] · terms[k]``."""
    total = np.zeros(np.shape(terms[REWARD_TERMS[0]]))
    for k in REWARD_TERMS:
        total = total + cfg.weights[k] * terms[k]
    return total
