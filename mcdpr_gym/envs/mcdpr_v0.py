"""``mcdpr_gym/MCDPR-v0`` and its variants: four differential-drive bases carry an
end-effector on eight cables to the goals of a paper-style scenario."""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import gymnasium as gym
import numpy as np

from mcdpr_gym.config import Preset, RobotConfig, get_preset
from mcdpr_gym.envs import core, fused
from mcdpr_gym.envs.backends import BulletRobot, KinematicRobot
from mcdpr_gym.envs.experts import Expert, make_expert
from mcdpr_gym.envs.render import check_frame_size, topview
from mcdpr_gym.model import kernels
from mcdpr_gym.scenario import (
    MAX_DIFFICULTY,
    Scenario,
    check_difficulty,
    generate_scenario,
    load_scenario,
    scenario_from_seed,
    validate_scenario,
)

BACKENDS = ("bullet", "kinematic")
_RESTART, _NO_RESTART = np.ones(1, dtype=bool), np.zeros(1, dtype=bool)


def default_ee_goal(scn: Scenario) -> np.ndarray:
    """The env's end-effector goal ``(3,)`` [m] for a scenario without one: the goal
    formation's centre at the start height."""
    return np.array([*np.asarray(scn.bases_goal, dtype=float).mean(axis=0), scn.ee_start[2]])


def scenario_goals(scn: Scenario) -> dict[str, np.ndarray]:
    """Base goals ``(4, 2)`` and the end-effector goal ``(3,)`` [m]; a scenario without an
    end-effector goal uses :func:`default_ee_goal`."""
    ee = scn.ee_goal if scn.ee_goal is not None else default_ee_goal(scn)
    return {"bases": np.asarray(scn.bases_goal, dtype=float), "ee": np.asarray(ee, dtype=float)}


def with_ee_goal(scn: Scenario) -> Scenario:
    """``scn`` with the end-effector goal the env scores (:func:`default_ee_goal` where the
    scenario has none), validated at the goal (eq. 5–7), so that the expert plans to the goal
    the episode's success asks for; ``ValueError`` when that goal is not feasible."""
    if scn.ee_goal is not None:
        return scn
    goal = default_ee_goal(scn)
    out = dataclasses.replace(scn, ee_goal=goal)
    try:
        validate_scenario(out)
    except ValueError as exc:
        raise ValueError(f"the scenario has no ee_goal, and the env's default (the goal "
                         f"formation's centre at the start height, "
                         f"{np.round(goal, 3).tolist()} m) is not feasible: {exc}; "
                         f"give an ee_goal") from None
    return out


def _scenario_option(value: Any) -> Scenario:
    """A scenario given to the env, validated (eq. 2–7 at start and goal); ``ValueError``
    naming ``options['scenario']`` and the problem otherwise."""
    if isinstance(value, (str, os.PathLike)):
        scn = load_scenario(value)  # validated, errors name the file
        try:
            return with_ee_goal(scn)
        except ValueError as exc:
            raise ValueError(f"{value}: {exc}") from None
    if isinstance(value, (Scenario, dict)):
        try:
            scn = value if isinstance(value, Scenario) else Scenario.from_dict(value)
            validate_scenario(scn)
            return with_ee_goal(scn)
        except ValueError as exc:
            raise ValueError(f"options['scenario']: {exc}") from None
    raise ValueError(f"options['scenario']: expected a Scenario, a mcdpr-scenario/1 dict or a "
                     f"file path, got {type(value).__name__}")


class MCDPREnv(gym.Env):
    """A mobile cable-driven parallel robot: four differential-drive bases, each with a column
    carrying two cables, hold a 0.1 m cube on eight cables; drive the bases and the cube to
    their goals past the obstacles without a collision, a slack or overlong cable, or a base
    tipping over.

    **Backends.** ``"bullet"``: PyBullet (DIRECT), wheels driven by velocity motors, cables as
    unilateral forces (the model's tensions plus length feedback, clipped to ``[t_min, t_max]``),
    tipping when a base tilts more than ``tip_angle_deg``. ``"kinematic"``: the model alone
    (exact differential-drive kinematics, the cube where commanded, tipping when eq. 7 has no
    solution), each step one compiled call (:mod:`mcdpr_gym.envs.fused`; ``MCDPR_KERNELS=numpy``:
    the NumPy reference); same spaces, many times faster.

    **Action** ``Box(-1, 1, (11,), float32)``: per base j ``(speed, turn)`` at indices
    ``2j, 2j+1`` scaled by ``RobotConfig.max_base_speed`` [m/s] and ``max_turn_rate`` [rad/s]
    (the axle centre's forward speed and the yaw rate), then the end-effector velocity
    ``(vx, vy, vz)`` scaled by ``RobotConfig.max_ee_speed`` [m/s] (cable lengths follow the
    commanded position). Actions outside the space raise ``ValueError``.

    **Observation** ``Box(-1000, 1000, (75,), float32)`` (values clipped to the box;
    :func:`mcdpr_gym.envs.core.observe`):
    per base x, y [m], cos θ, sin θ, speed [m/s], turn rate [rad/s], goal − position [m], the two
    nearest obstacles (dx, dy, clearance) [m]; the end-effector position, velocity and goal −
    position; tensions / t_max; γ_k, γ_s. The goal-conditioned variant has a ``Dict`` with
    ``observation`` (64 values: the same without the goal differences), ``achieved_goal`` and
    ``desired_goal`` (11: bases' x, y and the end-effector position [m]).

    **Reward** ``Σ weights[k] · terms[k]`` over the terms of :data:`core.REWARD_TERMS`
    (progress, margin, gamma, effort, collision, tipping, success; see
    :func:`core.reward_terms`), each in ``info["reward_terms"]``: progress, margin and gamma are
    potential-based shaping ``Φ(s') − Φ(s)`` (:func:`core.potentials`; a violation's end state
    gets the start's potentials), no term pays for time alive. The goal-conditioned variant's
    reward is :meth:`compute_reward`: 0 on success, −1 otherwise, −``EnvConfig.horizon`` on a
    violation. docs/env.md has a worked example.

    **Start.** ``reset(seed)`` draws a paper-style scenario from the env's generator;
    ``options={"scenario": Scenario | dict | path}`` or ``{"scenario_seed": int}`` picks one.
    **Difficulty** (``difficulty=`` or ``options={"difficulty": k}``, kept for later resets;
    :meth:`set_difficulty`): the graded tasks of :data:`mcdpr_gym.scenario.DIFFICULTIES`, 0 (the
    target obstacle only, the goal formation 0.5–1 m away) … 3 (the paper task, the default) for
    the drawn and the ``scenario_seed`` scenarios.

    **Episode end.** ``terminated`` on success, a collision (eq. 2, 3, 5, arena), a cable length
    outside ``[l_min, l_max]`` (eq. 6) or tipping; ``info["termination"]`` names which (or "").
    ``truncated`` by the registered ``max_episode_steps``. ``info`` carries the margins of
    docs/model.md, *Constraints* [m], ``wrench_ok`` (eq. 7 at the state), tensions, γ_k, γ_s
    and the reward terms.

    **Expert.** ``expert="adaptive-rrt"`` (any planner name, or an object with ``reset``/``act``)
    plans at every reset; :meth:`expert_action` is its action for the current state.

    **Version history.** v0: first release; 2026-12-15, the reward without a survival bonus
    (shaping, violation penalties; the id was kept, see docs/env.md).
    """

    # an instance attribute in gymnasium.Env (each env sets its own render_fps in __init__)
    metadata: dict[str, Any] = {"render_modes": ["rgb_array", "human"],  # noqa: RUF012
                                "render_fps": 10}
    goal_conditioned = False

    def __init__(self, backend: str = "bullet", preset: str | Preset = "paper",
                 config: core.EnvConfig | dict[str, Any] | None = None,
                 render_mode: str | None = None,
                 scenario: Any = None, expert: str | Expert | None = None,
                 expert_options: dict[str, Any] | None = None, width: int = 320,
                 height: int = 240, difficulty: int = MAX_DIFFICULTY) -> None:
        self._init_kwargs = {k: v for k, v in locals().items()
                             if k not in ("self", "__class__")}
        if backend not in BACKENDS:
            raise ValueError(f"backend = {backend!r}: expected one of {', '.join(BACKENDS)}")
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode = {render_mode!r}: expected None or one of "
                             f"{', '.join(self.metadata['render_modes'])}")
        if render_mode is not None:
            check_frame_size(width, height)
        self.backend, self.render_mode = backend, render_mode
        self.difficulty = check_difficulty(difficulty)
        self.preset = get_preset(preset) if isinstance(preset, str) else preset
        self.config = core.as_env_config(config)
        self.width, self.height = int(width), int(height)
        self._fixed_scenario = None if scenario is None else _scenario_option(scenario)
        self._expert = make_expert(expert, **(expert_options or {})) \
            if isinstance(expert, str) else expert
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.config.control_dt)}
        self.action_space, self.observation_space = core.make_spaces(self.config,
                                                                     self.goal_conditioned)
        self._robot: Any = None
        self._robot_cfg: RobotConfig | None = None
        # the kinematic backend's fused, compiled step (MCDPR_KERNELS=numpy: the NumPy one)
        self._use_fused = backend == "kinematic" and kernels.enabled()
        self._fused: fused.FusedKinematic | None = None
        self._fused_cfg: tuple[RobotConfig, Any] | None = None
        # the PyBullet backend's margins, reward, observation: compiled, the fused step's kernels
        self._use_measured = backend == "bullet" and kernels.enabled()
        self._measured: fused.FusedKinematic | None = None
        self._measured_cfg: tuple[RobotConfig, Any] | None = None
        if self._use_fused or self._use_measured:
            fused.warm_up(measured=self._use_measured)
        self.scenario: Scenario | None = None
        self._ended = False  # terminated: step() needs a reset() first
        self._figure: Any = None

    # -- pickling: rebuild from the constructor's arguments ---------------------------------
    def __getstate__(self) -> dict[str, Any]:
        return {"init_kwargs": self._init_kwargs}

    def __setstate__(self, state: dict[str, Any]) -> None:
        type(self).__init__(self, **state["init_kwargs"])

    # -- gymnasium API ----------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
              ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        scn = self._pick_scenario(options or {})
        expert_seed = int(self.np_random.integers(2**31))
        preset = scn.resolve() if scn.params or scn.preset != self.preset.name else self.preset
        self.scenario, self._active, self._ended = scn, preset, False
        self._goals = scenario_goals(scn)
        self._obstacles = np.asarray(scn.obstacles, dtype=float)
        self._place(scn, preset)
        self._t = 0.0
        self._state = self._read_state()
        if self._use_measured:
            self._measure(scn, preset)
        else:
            self._margins = self._margins_of(self._state)
            self._distance = float(core.goal_distance(self._state["bases"][:, :2],
                                                      self._state["ee"], self._goals))
            self._phi0 = self._phi = core.potentials(self._distance, self._margins,
                                                     self._state["gamma"], self.config)
        if self._expert is not None:
            self._expert.reset(scn, preset, self.config, expert_seed, backend=self.backend)
        return self._observation(), self._info("", None)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if self.scenario is None or self._robot is None:
            raise RuntimeError("step() before reset() or after close(): call env.reset() first")
        if self._ended:
            raise RuntimeError("step() after the episode terminated: call env.reset() first")
        a = core.check_action(action)
        if self._fused is not None:
            return self._step_fused(a)
        speed, turn, ee_vel = core.scale_action(a, self.active_preset.robot)
        if self.backend == "kinematic":
            self._robot.advance(speed[None], turn[None], ee_vel[None])
        else:
            self._robot.advance(speed, turn, ee_vel)
        self._t += self.config.control_dt
        s = self._state = self._read_state()
        if self._measured is not None:
            return self._step_measured(a)
        m = self._margins = self._margins_of(s)
        achieved, desired = core.goal_vectors(s, self._goals)
        success = core.is_success(achieved, desired, self.config)
        end = str(core.ending(m, s["tipped"], success)[()])
        distance = float(core.goal_distance(s["bases"][:, :2], s["ee"], self._goals))
        phi = core.potentials(distance, m, s["gamma"], self.config)
        terms = core.reward_terms(self._phi, phi, self._phi0, a, np.array(end))
        self._distance, self._phi = distance, phi
        self._ended = end != ""
        info = self._info(end, terms)
        if self.goal_conditioned:
            reward = float(core.goal_reward(achieved, desired, self.config, info))
        else:
            reward = float(core.total_reward(terms, self.config))
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, end != "", False, info

    def _step_fused(self, a: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """:meth:`step` as one compiled call (:mod:`mcdpr_gym.envs.fused`)."""
        f = self._fused
        assert f is not None
        f.step(a[None], _NO_RESTART)
        self._t += self.config.control_dt
        self._state = f.state(0)
        self._margins = self._margins_of(self._state)
        self._distance = float(f.batch.distance[0])
        return self._finish_fused_step(f.batch)

    def _finish_fused_step(self, b: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """The step's answer from the one-env fused batch ``b`` (its end, reward terms and
        reward), after the state, margins and distance are read."""
        end = str(fused.END_NAMES[b.end[0]])
        self._ended = end != ""
        info = self._info(end, {k: float(b.terms[0, n]) for n, k in enumerate(core.REWARD_TERMS)})
        reward = float(b.reward[0])
        if self.render_mode == "human":
            self.render()
        return self._observation(), reward, self._ended, False, info

    def _measure(self, scn: Scenario, preset: Preset) -> None:
        """At reset, the PyBullet backend's compiled evaluation: its arrays for the preset, the
        scenario, the start state (potentials, observation)."""
        key = (preset.robot, preset.constraints)
        if self._measured is None or self._measured_cfg != key:
            self._measured = fused.FusedKinematic(1, preset.robot, preset.constraints,
                                                  self.config, self.goal_conditioned)
            self._measured_cfg = key
        self._measured.set_pool(fused.pool_of([scn], [self._goals]))
        self._measured.evaluate_measured(self._state, None, True)
        self._read_measured()

    def _read_measured(self) -> None:
        b = self._measured.batch if self._measured is not None else None
        assert b is not None
        self._margins = {k: float(b.margins[0, n]) for n, k in enumerate(fused.MARGIN_NAMES)}
        self._distance = float(b.distance[0])

    def _step_measured(self, a: np.ndarray) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """The rest of :meth:`step` on PyBullet's state as one compiled call (margins, goals,
        end, reward, observation: :meth:`fused.FusedKinematic.evaluate_measured`)."""
        f = self._measured
        assert f is not None
        f.evaluate_measured(self._state, a, False)
        self._read_measured()
        return self._finish_fused_step(f.batch)

    def render(self) -> np.ndarray | None:
        if self.render_mode is None or self.scenario is None:
            return None
        img = self._image()
        if self.render_mode == "rgb_array":
            return img
        import matplotlib.pyplot as plt  # "human": a window that is updated at every step

        if self._figure is None:
            self._figure = plt.figure("mcdpr-gym")
            self._axes_image = plt.imshow(img)
            plt.axis("off")
        self._axes_image.set_data(img)
        plt.pause(1e-3)
        return None

    def close(self) -> None:
        self._release_robot()
        self.scenario = None  # step() and render() need a reset() again
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None

    def set_difficulty(self, difficulty: int) -> None:
        """The difficulty level of the scenarios drawn from the next reset on (what a
        curriculum calls through ``env_method``); ``ValueError`` unless in 0 … 3."""
        self.difficulty = check_difficulty(difficulty)

    # -- the expert -------------------------------------------------------------------------
    def expert_action(self) -> np.ndarray:
        """The expert's action (float32, in the action space) for the current state."""
        if self._expert is None:
            raise ValueError("expert_action(): this env has no expert; make it with "
                             "expert='adaptive-rrt' (or another planner name)")
        if self.scenario is None:
            raise RuntimeError("expert_action() before reset(): call env.reset() first")
        a = np.asarray(self._expert.act(self._t, self.state), dtype=np.float32)
        return np.clip(a, -1.0, 1.0)

    @property
    def active_preset(self) -> Preset:
        """The preset of the current scenario (its parameter overrides applied)."""
        return self._active

    @property
    def expert(self) -> Expert | None:
        return self._expert

    @property
    def state(self) -> dict[str, Any]:
        """The backend's state (copies): poses, speeds, end-effector, tensions, γ, margins."""
        s = {k: np.copy(v) for k, v in self._state.items() if k != "cs"}
        return {**s, "margins": dict(self._margins), "time": self._t}

    # -- internals --------------------------------------------------------------------------
    def _pick_scenario(self, options: dict[str, Any]) -> Scenario:
        if not isinstance(options, dict):
            raise ValueError(f"options: expected a dict, got {type(options).__name__}")
        unknown = set(options) - {"scenario", "scenario_seed", "difficulty"}
        if unknown:
            raise ValueError(f"options: unknown keys {sorted(map(str, unknown))}; expected "
                             "'scenario', 'scenario_seed' or 'difficulty'")
        if "difficulty" in options:
            self.difficulty = check_difficulty(options["difficulty"], "options['difficulty']")
        if "scenario" in options and "scenario_seed" in options:
            raise ValueError("options: give 'scenario' or 'scenario_seed', not both")
        if "scenario" in options:
            return _scenario_option(options["scenario"])
        if "scenario_seed" in options:
            return scenario_from_seed(options["scenario_seed"], self.preset, self._level(),
                                      name="options['scenario_seed']")
        if self._fixed_scenario is not None:
            return self._fixed_scenario
        return generate_scenario(self.np_random, self.preset, difficulty=self._level())

    def _level(self) -> int | None:
        """The difficulty for generation; None at the paper level (the preset's own scene)."""
        return None if self.difficulty == MAX_DIFFICULTY else self.difficulty

    def _place(self, scn: Scenario, preset: Preset) -> None:
        if self._use_fused:
            self._place_fused(scn, preset)
            return
        if self._robot is None or self._robot_cfg != preset.robot:
            self._release_robot()
            self._robot = KinematicRobot(1, preset.robot, self.config) \
                if self.backend == "kinematic" else BulletRobot(preset.robot, self.config)
            self._robot_cfg = preset.robot
        if self.backend == "kinematic":
            self._robot.place(np.array([0]), np.asarray(scn.bases_start)[None],
                              np.asarray(scn.ee_start)[None])
        else:
            self._robot.place(scn)

    def _place_fused(self, scn: Scenario, preset: Preset) -> None:
        if self._fused is None or self._fused_cfg != (preset.robot, preset.constraints):
            self._fused = fused.FusedKinematic(1, preset.robot, preset.constraints, self.config,
                                               self.goal_conditioned)
            self._fused_cfg = (preset.robot, preset.constraints)
        self._robot = self._fused
        self._fused.set_pool(fused.pool_of([scn], [self._goals]))
        self._fused.step(None, _RESTART)

    def _release_robot(self) -> None:
        if self._robot is not None and hasattr(self._robot, "close"):
            self._robot.close()
        self._robot = None

    def _read_state(self) -> dict[str, Any]:
        if self._fused is not None:
            return self._fused.state(0)
        s = self._robot.state()
        if self.backend != "kinematic":
            return s
        out = {k: v[0] for k, v in s.items() if k != "cs"}
        cs = s["cs"]
        out["cs"] = type(cs)(**{f: getattr(cs, f)[0] for f in cs.__dataclass_fields__})
        return out

    def _margins_of(self, s: dict[str, Any]) -> dict[str, float]:
        if self._fused is not None:
            m = self._fused.batch.margins[0]
            return {k: float(m[n]) for n, k in enumerate(fused.MARGIN_NAMES)}
        p, scn = self._active, self._current()
        m = core.margins(s["bases"], s["ee"], s["cs"], p.robot, p.constraints, self._obstacles,
                         np.asarray(scn.arena, dtype=float))
        return {k: float(v) for k, v in m.items()}

    def _current(self) -> Scenario:
        if self.scenario is None:
            raise RuntimeError("no scenario yet: call env.reset() first")
        return self.scenario

    def _observation(self) -> Any:
        compiled = self._fused if self._fused is not None else self._measured
        if compiled is not None:
            b = compiled.batch
            if not self.goal_conditioned:
                return b.obs[0].copy()
            return {"observation": b.obs[0].copy(), "achieved_goal": b.achieved[0].copy(),
                    "desired_goal": b.desired[0].copy()}
        return core.observation(self._state, self._goals, self._obstacles, self._active.robot,
                                self.config, self.goal_conditioned)

    def _info(self, end: str, terms: dict[str, Any] | None) -> dict[str, Any]:
        s = self._state
        info = {
            "is_success": end == "success",
            "termination": end,
            "time": self._t,
            "margins": dict(self._margins),
            "wrench_ok": bool(s["wrench_ok"]),
            "tipped": bool(s["tipped"]),
            "tensions": np.array(s["tensions"], dtype=float),
            "gamma_k": float(s["gamma"][0]),
            "gamma_s": float(s["gamma"][1]),
        }
        if terms is not None:
            info["reward_terms"] = {k: float(v) for k, v in terms.items()}
        return info

    def _image(self) -> np.ndarray:
        if self.backend == "bullet":
            return self._robot.render(self.width, self.height)
        s, scn = self._state, self._current()
        return topview(scn.arena, scn.obstacles, scn.target_obstacle, self._goals["bases"],
                       s["bases"], s["ee"], self._active.robot.base_radius, self.width,
                       self.height)


class MCDPRGoalEnv(MCDPREnv):
    """The goal-conditioned variant of :class:`MCDPREnv` (for HER): a ``Dict`` observation
    ``observation / achieved_goal / desired_goal`` and the sparse reward :meth:`compute_reward`.
    Everything else (backends, actions, episode end, info) is the same."""

    goal_conditioned = True

    def __init__(self, goal_conditioned: bool = True, **kwargs: Any) -> None:
        if goal_conditioned is not True:
            raise ValueError("goal_conditioned: MCDPRGoalEnv is always goal-conditioned; use "
                             "MCDPREnv for the flat observation")
        super().__init__(**kwargs)
        self._init_kwargs = {"goal_conditioned": True, **kwargs}

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray,
                       info: Any) -> np.ndarray:
        """Sparse goal reward, vectorised over leading axes: 0 where every base is within
        ``goal_tolerance`` of its goal and the cube within ``ee_goal_tolerance``, else −1;
        −``EnvConfig.horizon`` where ``info`` (one dict, or dicts over the leading axis) names a
        violation in ``"termination"``; without info (or empty ones) only the goals count."""
        return core.goal_reward(np.asarray(achieved_goal), np.asarray(desired_goal), self.config,
                                info)
