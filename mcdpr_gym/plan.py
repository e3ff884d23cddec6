"""The ``Plan`` record and the ``mcdpr-plan/1`` file (docs/planner.md, *The plan file*).

Every planner returns a :class:`Plan` and writes the same file, which a controller, a plot or
another tool can read without this package: plain JSON, lengths in metres, angles in radians
(except ``beta_max_deg``), time in seconds, tensions in newtons. Cable order ``2·j + i``.

A failed plan is still a plan: ``success = False``, a ``message`` saying why, and whatever
waypoints were found (possibly none). Files are written atomically.

Reproducibility: the file holds only what the seed determines, so the same seed gives the same
file byte for byte. The wall-clock planning time is kept on the record (``Plan.timing``) and
written as ``stats.planning_time_s`` only when asked (``write(..., record_time=True)``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mcdpr_gym.config import PARAM_FIELDS, Preset, get_preset
from mcdpr_gym.io import read_json, write_json_atomic
from mcdpr_gym.model.constraints import CONSTRAINTS, state_margins
from mcdpr_gym.model.motion import difference_excess, first_differences
from mcdpr_gym.scenario import (
    MAX_ABS,
    MAX_SEED,
    Scenario,
    only_numbers,
    scenario_problems,
    state_problems,
)

SCHEMA = "mcdpr-plan/1"

WAYPOINT_SHAPES: dict[str, tuple[int, ...]] = {
    "t": (), "bases": (4, 3), "ee": (3,), "gamma_k": (), "gamma_s": (), "tensions": (8,),
}
TRAJECTORY_SHAPES: dict[str, tuple[int, ...]] = {
    "t": (), "bases": (4, 3), "ee": (3,), "wheel_speeds": (4, 2),
}
TRAJECTORY_REQUIRED = ("t", "bases", "ee")
MAX_DURATION_S = 3600.0  # longest plan a file may hold [s] (docs/model.md, "Limits")


def _block(name: str, data: Any, shapes: dict[str, tuple[int, ...]],
           required: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Check a waypoints/trajectory block: arrays of a common length with known row shapes."""
    if not isinstance(data, dict):
        raise ValueError(f"{name}: expected an object")
    unknown = sorted(set(data) - set(shapes))
    if unknown:
        raise ValueError(f"{name}: unknown field(s) {', '.join(unknown)}")
    missing = [k for k in required if k not in data]
    if missing:
        raise ValueError(f"{name}: missing field(s) {', '.join(missing)}")
    out: dict[str, np.ndarray] = {}
    n = None
    for key, value in data.items():
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name}.{key}: expected numbers") from None
        if arr.size == 0:
            arr = arr.reshape((0,) + shapes[key])
        if arr.shape[1:] != shapes[key]:
            want = "(N" + "".join(f", {s}" for s in shapes[key]) + ")"
            raise ValueError(f"{name}.{key}: expected shape {want}, got {arr.shape}")
        if n is not None and arr.shape[0] != n:
            raise ValueError(f"{name}.{key}: expected {n} rows like the other fields, "
                             f"got {arr.shape[0]}")
        n = arr.shape[0]
        out[key] = arr
    if "t" in out and len(out["t"]) > 1 and not np.all(np.diff(out["t"]) > 0):
        raise ValueError(f"{name}.t: expected strictly increasing times")
    return out


def _file_numbers(name: str, data: Any, shapes: dict[str, tuple[int, ...]]) -> None:
    """The checks of a block read from a file, before it becomes arrays: JSON numbers only (no
    strings, booleans or null), finite, within ±``MAX_ABS``, and at most ``MAX_DURATION_S``
    long; ``ValueError`` naming the field otherwise."""
    if not isinstance(data, dict):
        raise ValueError(f"{name}: expected an object")
    for key, value in data.items():
        if key not in shapes:
            continue  # _block names the unknown fields
        if not only_numbers(value, len(shapes[key]) + 1):
            raise ValueError(f"{name}.{key}: expected numbers (not strings, booleans or null)")
        try:
            arr = np.array(value, dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise ValueError(f"{name}.{key}: expected numbers of row shape "
                             f"{shapes[key]}") from None
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name}.{key}: expected finite numbers")
        if arr.size and np.max(np.abs(arr)) > MAX_ABS:
            raise ValueError(f"{name}.{key}: expected numbers within ±{MAX_ABS:g}")
        if key == "t" and arr.ndim == 1 and len(arr) > 1 and arr[-1] - arr[0] > MAX_DURATION_S:
            raise ValueError(f"{name}.t: spans {arr[-1] - arr[0]:g} s, at most "
                             f"{MAX_DURATION_S:g} s allowed")


def _empty(shapes: dict[str, tuple[int, ...]], keys: tuple[str, ...]) -> dict[str, np.ndarray]:
    return {k: np.zeros((0,) + shapes[k]) for k in keys}


@dataclass(eq=False)
class Plan:
    """A plan for the four bases and the end-effector, as in the ``mcdpr-plan/1`` file."""

    planner: str
    scenario: Scenario
    params: dict[str, Any]
    success: bool = False
    message: str = ""
    seed: int | None = None
    waypoints: dict[str, np.ndarray] = field(
        default_factory=lambda: _empty(WAYPOINT_SHAPES, tuple(WAYPOINT_SHAPES)))
    trajectory: dict[str, np.ndarray] = field(
        default_factory=lambda: _empty(TRAJECTORY_SHAPES, TRAJECTORY_REQUIRED))
    stats: dict[str, Any] = field(default_factory=dict)
    timing: dict[str, float] = field(default_factory=dict)  # wall-clock [s], not in the file

    def __post_init__(self) -> None:
        self.waypoints = _block("waypoints", self.waypoints, WAYPOINT_SHAPES,
                                tuple(WAYPOINT_SHAPES))
        self.trajectory = _block("trajectory", self.trajectory, TRAJECTORY_SHAPES,
                                 TRAJECTORY_REQUIRED)

    # -- derived quantities -----------------------------------------------------------------
    @property
    def duration(self) -> float:
        """Duration of the trajectory [s] (0 for an empty plan)."""
        t = self.trajectory["t"]
        return float(t[-1] - t[0]) if len(t) else 0.0

    @property
    def path_length(self) -> float:
        """Cost eq. 15: summed length [m] of the four bases' waypoint paths."""
        b = self.waypoints["bases"][:, :, :2]
        return float(np.sum(np.linalg.norm(np.diff(b, axis=0), axis=-1))) if len(b) else 0.0

    @property
    def gamma_avg(self) -> float:
        """Mean γ = γ_k + γ_s over the waypoints (NaN for an empty plan)."""
        g = self.waypoints["gamma_k"] + self.waypoints["gamma_s"]
        return float(np.mean(g)) if len(g) else float("nan")

    # -- file -------------------------------------------------------------------------------
    def to_dict(self, record_time: bool = False) -> dict[str, Any]:
        """The ``mcdpr-plan/1`` document."""
        stats = dict(self.stats)
        stats["planning_time_s"] = self.timing.get("planning_time_s") if record_time else None
        return {
            "schema": SCHEMA,
            "planner": self.planner,
            "seed": self.seed,
            "success": bool(self.success),
            "message": self.message,
            "scenario": self.scenario.block(),
            "params": self.params,
            "waypoints": {k: v.tolist() for k, v in self.waypoints.items()},
            "trajectory": {k: v.tolist() for k, v in self.trajectory.items()},
            "stats": stats,
        }

    def write(self, path: str | os.PathLike[str], record_time: bool = False) -> None:
        """Write the plan file atomically (a crash never leaves half a file)."""
        write_json_atomic(path, self.to_dict(record_time=record_time))

    @classmethod
    def from_dict(cls, doc: Any) -> Plan:
        """Parse a ``mcdpr-plan/1`` document; ``ValueError`` naming the field otherwise.

        Checks the types of every field (``success`` a boolean, ``planner`` a string, ...), the
        numbers of the waypoints and the trajectory (finite, within ±``MAX_ABS``, at most
        ``MAX_DURATION_S`` long), the scenario block as a scenario (its arrays; obstacles of
        positive size in an ordered arena) and ``params`` against the preset. Whether the plan
        satisfies the constraints is :func:`plan_problems`' question.
        """
        _check_fields(doc)
        stats, timing = _stats(doc.get("stats"))
        seed, message = doc.get("seed"), doc.get("message", "")
        if not isinstance(doc["scenario"], dict):
            raise ValueError("scenario: expected an object")
        scenario = Scenario.from_dict({**doc["scenario"], "seed": seed})
        _check_scene(scenario)
        plan_params(scenario, doc["params"])
        _file_numbers("waypoints", doc["waypoints"], WAYPOINT_SHAPES)
        _file_numbers("trajectory", doc["trajectory"], TRAJECTORY_SHAPES)
        return cls(planner=doc["planner"], scenario=scenario, params=doc["params"],
                   success=doc["success"], message=message, seed=seed,
                   waypoints=doc["waypoints"], trajectory=doc["trajectory"], stats=stats,
                   timing=timing)


def _check_fields(doc: Any) -> None:
    """The top level of a plan document: an object of the known fields, each of its type."""
    if not isinstance(doc, dict):
        raise ValueError("plan: expected a JSON object")
    if doc.get("schema") != SCHEMA:
        raise ValueError(f"schema = {doc.get('schema')!r}: expected {SCHEMA!r}")
    missing = [k for k in ("planner", "success", "scenario", "params", "waypoints",
                           "trajectory") if k not in doc]
    if missing:
        raise ValueError(f"plan: missing field(s) {', '.join(missing)}")
    known = {"schema", "planner", "seed", "success", "message", "scenario", "params",
             "waypoints", "trajectory", "stats"}
    unknown = sorted(set(doc) - known)
    if unknown:
        raise ValueError(f"plan: unknown field(s) {', '.join(unknown)}")
    if not isinstance(doc["planner"], str):
        raise ValueError(f"planner = {doc['planner']!r}: expected a planner name")
    if not isinstance(doc["success"], bool):
        raise ValueError(f"success = {doc['success']!r}: expected true or false")
    message = doc.get("message", "")
    if not isinstance(message, str):
        raise ValueError(f"message = {message!r}: expected a string")
    seed = doc.get("seed")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)
                             or not 0 <= seed <= MAX_SEED):
        raise ValueError(f"seed = {seed!r}: expected an integer in [0, 2^64 - 1] or null")
    if not isinstance(doc["params"], dict):
        raise ValueError("params: expected an object")
    for key, value in doc["params"].items():
        if key in PARAM_FIELDS and not only_numbers(value, 2):
            raise ValueError(f"params.{key}: expected a number or a list of numbers "
                             "(not strings or booleans)")


def _stats(stats: Any) -> tuple[dict[str, Any], dict[str, float]]:
    """The ``stats`` object of a plan document, and its ``planning_time_s`` as the timing."""
    if stats is None:
        stats = {}
    if not isinstance(stats, dict):
        raise ValueError("stats: expected an object")
    timing: dict[str, float] = {}
    spent = stats.get("planning_time_s")
    if spent is not None:
        if not (only_numbers(spent, 0) and np.isfinite(spent) and spent >= 0):
            raise ValueError(f"stats.planning_time_s = {spent!r}: expected a non-negative "
                             "number or null")
        timing["planning_time_s"] = float(spent)
    return {k: v for k, v in stats.items() if k != "planning_time_s"}, timing


def _check_scene(scn: Scenario) -> None:
    """What a plot or a simulation cannot draw: obstacles of non-positive size, an arena whose
    corners are out of order (``ValueError`` naming the field)."""
    xmin, ymin, xmax, ymax = scn.arena
    if not (xmin < xmax and ymin < ymax):
        raise ValueError(f"scenario.arena = {scn.arena.tolist()}: expected xmin < xmax and "
                         "ymin < ymax")
    for q, (_, _, r, h) in enumerate(scn.obstacles):
        if r <= 0 or h <= 0:
            raise ValueError(f"scenario.obstacles[{q}]: radius and height must be > 0, got "
                             f"r = {r:g}, h = {h:g}")


def plan_params(scenario: Scenario, params: dict[str, Any]) -> Preset:
    """The preset of a plan: its scenario's preset with the plan's ``params`` applied (keys that
    are not parameters ignored); ``ValueError`` naming the parameter otherwise."""
    known = {k: v for k, v in params.items() if k in PARAM_FIELDS}
    try:
        return get_preset(scenario.preset).with_params(known)
    except (TypeError, ValueError) as exc:
        text = str(exc)
        raise ValueError(text if text.startswith("params") else f"params: {text}") from None


def plan_problems(plan: Plan, trajectory: bool | None = None) -> list[str]:
    """Everything that breaks a constraint in ``plan``, as messages (empty when it is valid):
    the scenario as a scenario file is checked (:func:`mcdpr_gym.scenario.scenario_problems`),
    every waypoint (eq. 2, 3, 5–7 and the arena) and, for a successful plan (or with
    ``trajectory=True``), the trajectory (:func:`trajectory_problems`). Eq. 4 is not checked,
    nor eq. 7 between the waypoints (it depends on the accelerations, which the file does not
    hold: the planner's dense re-check has it).
    """
    preset = plan_params(plan.scenario, plan.params)
    out = scenario_problems(plan.scenario, preset)
    if out:
        return [f"scenario: {p}" for p in out]
    wp = plan.waypoints
    if plan.success and len(wp["t"]) < 2:
        return [f"waypoints: {len(wp['t'])} in a successful plan; expected at least 2 (the "
                "start and the goal)"]
    for k in range(len(wp["t"])):
        out += state_problems(f"waypoints[{k}]", wp["bases"][k], wp["ee"][k], plan.scenario,
                              preset)
        out += _tension_problems(f"waypoints[{k}]", wp["tensions"][k], preset)
        if out:
            return out
    if plan.success if trajectory is None else trajectory:
        out += trajectory_problems(plan, preset)
    return out


def _tension_problems(label: str, tensions: np.ndarray, preset: Preset) -> list[str]:
    """The waypoint's tensions ``(8,)`` [N] outside ``[t_min, t_max]`` (docs/planner.md, the
    plan file), as one message."""
    r = preset.robot
    bad = np.flatnonzero((tensions < r.t_min - 1e-6) | (tensions > r.t_max + 1e-6))
    if not bad.size:
        return []
    c = int(bad[0])
    return [f"{label}.tensions[{c}] = {tensions[c]:.6g} N: expected within [t_min, t_max] = "
            f"[{r.t_min:g}, {r.t_max:g}] N"]


END_TOLERANCE = 1e-6  # how far [m, rad] the trajectory's ends may lie from the scenario's
LATERAL_TOLERANCE = 0.01  # the axle's sideways speed [m/s] a sampled differential drive keeps


def trajectory_problems(plan: Plan, preset: Preset) -> list[str]:
    """What breaks the rules in ``plan``'s trajectory (at most one message per rule):

    * its times increase strictly;
    * every sample keeps eq. 2, 3, 5, 6 and the arena (the end-effector included);
    * the difference quotients of the samples keep every motion limit of ``RobotConfig``
      (:mod:`mcdpr_gym.model.motion`: a quotient is a mean of the rate, so this holds for any
      trajectory within the limits);
    * the bases drive as differential drives: the axle, ``axle_offset`` behind the column, moves
      along the heading (sideways at most :data:`LATERAL_TOLERANCE`, the error of the samples);
    * it starts at the scenario's start state and ends at its goal (bases and end-effector,
      within :data:`END_TOLERANCE`), at rest (wheel speeds).
    """
    tr, scn, robot = plan.trajectory, plan.scenario, preset.robot
    t, B, P = tr["t"], tr["bases"], tr["ee"]
    if len(t) < 2:
        return [f"trajectory: {len(t)} sample(s); expected at least 2"]
    if not np.all(np.diff(t) > 0):
        k = int(np.flatnonzero(np.diff(t) <= 0)[0])
        return [f"trajectory[{k + 1}]: t = {t[k + 1]:.6g} s does not follow t = {t[k]:.6g} s"]
    out = []
    margins = state_margins(B, P, robot, preset.constraints, scn.obstacles, scn.arena,
                            with_wrench=False)
    for name, m in margins.items():
        per = m.reshape(len(t), -1).min(axis=1)
        bad = np.flatnonzero(per <= 0 if name in STRICT else per < 0)
        if bad.size:
            k = int(bad[0])
            info = CONSTRAINTS[name]
            out.append(f"trajectory[{k}] (t = {t[k]:.2f} s) breaks eq. {info.eq} ({info.text}); "
                       f"margin {per[k]:.4f} {info.unit} ({bad.size} samples)")
    for name, (excess, k) in difference_excess(t, B, P, tr.get("wheel_speeds"), robot).items():
        out.append(f"trajectory[{k}] (t = {t[k]:.2f} s): {name} = {getattr(robot, name):g} "
                   f"exceeded by {100 * excess:.1f} % (difference quotient of the samples)")
    side = _axle_lateral_speed(t, B, robot.axle_offset)
    if side.max() > LATERAL_TOLERANCE:
        k, j = (int(i) for i in np.unravel_index(np.argmax(side), side.shape))
        out.append(f"trajectory[{k}] (t = {t[k]:.2f} s): base {j}'s axle moves sideways at "
                   f"{side[k, j]:.3f} m/s; a differential drive moves along its heading")
    return out + _end_problems(tr, scn)


STRICT = ("base_separation", "base_obstacle", "cable_obstacle")  # '>' in eq. 2, 3, 5


def _end_problems(tr: dict[str, np.ndarray], scn: Scenario) -> list[str]:
    """The trajectory's first and last samples against the scenario's start and goal."""
    out = []
    start = np.asarray(scn.bases_start, dtype=float)
    turn = np.abs(np.angle(np.exp(1j * (tr["bases"][0, :, 2] - start[:, 2]))))
    gaps = {"start bases": float(np.abs(tr["bases"][0, :, :2] - start[:, :2]).max()),
            "start headings": float(turn.max()),
            "start end-effector": float(np.abs(tr["ee"][0] - scn.ee_start).max()),
            "goal bases": float(np.abs(tr["bases"][-1, :, :2] - scn.bases_goal).max())}
    if scn.ee_goal is not None:
        gaps["goal end-effector"] = float(np.abs(tr["ee"][-1] - scn.ee_goal).max())
    for what, gap in gaps.items():
        if gap > END_TOLERANCE:
            k = 0 if what.startswith("start") else len(tr["t"]) - 1
            out.append(f"trajectory[{k}]: {what} {gap:.4g} from the scenario's "
                       f"(expected within {END_TOLERANCE:g})")
    wheel = tr.get("wheel_speeds")
    if wheel is not None and np.abs(wheel[[0, -1]]).max() > END_TOLERANCE:
        out.append("trajectory: the wheels turn at the first or last sample (expected at rest)")
    return out


def _axle_lateral_speed(t: np.ndarray, bases: np.ndarray, d: float) -> np.ndarray:
    """``(N − 1, 4)`` [m/s]: the axle's mean velocity over each interval across the mean heading
    (the axle lies ``d`` [m] behind the column, bases ``(N, 4, 3)``)."""
    th = np.unwrap(bases[..., 2], axis=0)
    axle = bases[..., :2] - d * np.stack([np.cos(th), np.sin(th)], axis=-1)
    v = first_differences(t, axle)
    mid = 0.5 * (th[1:] + th[:-1])
    return np.abs(-np.sin(mid) * v[..., 0] + np.cos(mid) * v[..., 1])


def read_plan(path: str | os.PathLike[str], verify: bool = False) -> Plan:
    """Read a plan file (checked as in :meth:`Plan.from_dict`; with ``verify``, also against
    the constraints, :func:`plan_problems`); every problem raises ``ValueError`` prefixed with
    the file name."""
    doc = read_json(path)
    try:
        plan = Plan.from_dict(doc)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    if verify:
        raise_problems(path, plan_problems(plan))
    return plan


def raise_problems(path: str | os.PathLike[str], problems: list[str]) -> None:
    """``ValueError`` with the first of ``problems`` of the file ``path`` (and a count of the
    others); nothing when there are none."""
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise ValueError(f"{path}: {problems[0]}{more}")
