"""Scenarios: the seeded paper-style generator, validation, and the ``mcdpr-scenario/1`` JSON file.

A scenario is the ``scenario`` block of the plan file (docs/planner.md, *The plan file*): arena,
cylindrical obstacles ``[x, y, r, h]``, the index of the target obstacle, base start poses
``(x, y, θ)`` and goal positions, end-effector start and (optional) goal. Lengths in metres,
angles in radians. Base j of a formation sits at angle ``225° + 90° j`` around its centre (see
:func:`mcdpr_gym.config.cube_corner_anchors`).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from mcdpr_gym.config import PARAM_FIELDS, Preset, get_preset
from mcdpr_gym.io import read_json, write_json_atomic
from mcdpr_gym.model.constraints import BASE_PAIRS, CONSTRAINTS, state_margins

SCHEMA = "mcdpr-scenario/1"
FORMATION_SIGNS = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])


# Limits of a scenario (docs/model.md, "Limits"): far beyond any real arena, small enough that
# validation stays fast and no arithmetic overflows.
MAX_ABS = 1.0e4  # largest magnitude of any coordinate or size [m]
MAX_OBSTACLES = 500  # obstacles per scenario (the overlap check is quadratic)


MAX_SEED = 2**64 - 1  # largest seed a scenario or plan file holds (NumPy takes any; a file keeps
# 64 bits), the same for every command


def only_numbers(value: Any, depth: int = 3) -> bool:
    """Whether ``value`` is a number or nested lists of numbers (at most ``depth`` levels);
    booleans and strings are not numbers, although NumPy would convert them, and neither are
    integers beyond the float range."""
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, int):
        return abs(value) <= 2**1023
    if isinstance(value, (float, np.integer, np.floating)):
        return True
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "iuf" and value.ndim <= depth
    if isinstance(value, (list, tuple)) and depth > 0:
        return all(only_numbers(v, depth - 1) for v in value)
    return False


def _array(name: str, value: Any, shape: tuple[int | None, ...]) -> np.ndarray:
    want = str(tuple("Q" if s is None else s for s in shape)).replace("'", "")  # "(Q, 4)", "(3,)"
    if not only_numbers(value, len(shape)):
        raise ValueError(f"scenario.{name}: expected numbers of shape {want} (not strings or "
                         "booleans)")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"scenario.{name}: expected numbers of shape {want}") from None
    if shape[0] is None and arr.size == 0:
        raise ValueError(f"scenario.{name}: expected at least one row of shape {want} (the "
                         "target obstacle among them), got none")
    ok = arr.ndim == len(shape) and all(s is None or s == n for s, n in zip(shape, arr.shape,
                                                                              strict=False))
    if not ok:
        raise ValueError(f"scenario.{name}: expected shape {want}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"scenario.{name}: expected finite numbers")
    if np.any(np.abs(arr) > MAX_ABS):
        raise ValueError(f"scenario.{name}: expected numbers within ±{MAX_ABS:g} m")
    if shape[0] is None and len(arr) > MAX_OBSTACLES:
        raise ValueError(f"scenario.{name}: {len(arr)} rows, at most {MAX_OBSTACLES} allowed")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Scenario:
    """One planning problem. Arrays are read-only; build variants with :meth:`to_dict`."""

    arena: np.ndarray  # (4,) xmin, ymin, xmax, ymax [m]
    obstacles: np.ndarray  # (Q, 4) x, y, r, h [m]
    target_obstacle: int
    bases_start: np.ndarray  # (4, 3) x, y, θ [m, rad]
    bases_goal: np.ndarray  # (4, 2) x, y [m]
    ee_start: np.ndarray  # (3,) [m]
    ee_goal: np.ndarray | None = None  # (3,) [m] or None (free end position)
    params: dict[str, Any] = field(default_factory=dict)  # overrides of the preset's params
    preset: str = "paper"
    seed: int | None = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        set_(self, "arena", _array("arena", self.arena, (4,)))
        set_(self, "obstacles", _array("obstacles", self.obstacles, (None, 4)))
        set_(self, "bases_start", _array("bases_start", self.bases_start, (4, 3)))
        set_(self, "bases_goal", _array("bases_goal", self.bases_goal, (4, 2)))
        set_(self, "ee_start", _array("ee_start", self.ee_start, (3,)))
        if self.ee_goal is not None:
            set_(self, "ee_goal", _array("ee_goal", self.ee_goal, (3,)))
        t = self.target_obstacle
        if isinstance(t, bool) or not isinstance(t, (int, np.integer)) \
                or not 0 <= t < len(self.obstacles):
            raise ValueError(f"scenario.target_obstacle = {t!r}: expected an integer index in "
                             f"[0, {len(self.obstacles) - 1}]")
        set_(self, "target_obstacle", int(t))
        if not isinstance(self.params, dict):
            raise ValueError("scenario.params: expected an object of parameter overrides")
        for key, value in self.params.items():
            if not only_numbers(value, 2):
                raise ValueError(f"scenario.params.{key}: expected a number or a list of "
                                 "numbers (not strings or booleans)")
        if not isinstance(self.preset, str):
            raise ValueError(f"scenario.preset = {self.preset!r}: expected a preset name")

    def resolve(self) -> Preset:
        """The preset with this scenario's parameter overrides applied."""
        return get_preset(self.preset).with_params(self.params)

    def block(self) -> dict[str, Any]:
        """The plan file's ``scenario`` block (docs/planner.md, *The plan file*)."""
        return {
            "arena": self.arena.tolist(),
            "obstacles": self.obstacles.tolist(),
            "target_obstacle": self.target_obstacle,
            "bases_start": self.bases_start.tolist(),
            "bases_goal": self.bases_goal.tolist(),
            "ee_start": self.ee_start.tolist(),
            "ee_goal": None if self.ee_goal is None else self.ee_goal.tolist(),
        }

    def to_dict(self) -> dict[str, Any]:
        """The ``mcdpr-scenario/1`` document."""
        return {"schema": SCHEMA, "preset": self.preset, "seed": self.seed, **self.block(),
                "params": dict(self.params)}

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> Scenario:
        """Parse a ``mcdpr-scenario/1`` document (or a plan file's ``scenario`` block)."""
        if not isinstance(doc, dict):
            raise ValueError("scenario: expected a JSON object")
        schema = doc.get("schema", SCHEMA)
        if schema != SCHEMA:
            raise ValueError(f"schema = {schema!r}: expected {SCHEMA!r}")
        required = ("arena", "obstacles", "target_obstacle", "bases_start", "bases_goal",
                    "ee_start")
        missing = [k for k in required if k not in doc]
        if missing:
            raise ValueError(f"scenario: missing field(s) {', '.join(missing)}")
        known = set(required) | {"schema", "ee_goal", "params", "preset", "seed"}
        unknown = sorted(set(doc) - known)
        if unknown:
            raise ValueError(f"scenario: unknown field(s) {', '.join(unknown)}")
        seed = doc.get("seed")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int)
                                 or not 0 <= seed <= MAX_SEED):
            raise ValueError(f"scenario.seed = {seed!r}: expected an integer in [0, 2^64 - 1] "
                             "or null")
        scn = cls(arena=doc["arena"], obstacles=doc["obstacles"],
                  target_obstacle=doc["target_obstacle"], bases_start=doc["bases_start"],
                  bases_goal=doc["bases_goal"], ee_start=doc["ee_start"],
                  ee_goal=doc.get("ee_goal"), params=doc.get("params") or {},
                  preset=doc.get("preset", "paper"), seed=seed)
        scn.resolve()  # unknown preset or bad parameter values raise here
        return scn


# -- generation ---------------------------------------------------------------------------

def formation(centre: np.ndarray, side: float) -> np.ndarray:
    """Square formation of side ``side`` [m] around ``centre (2,)``: base positions ``(4, 2)``."""
    return np.asarray(centre, dtype=float) + 0.5 * side * FORMATION_SIGNS


def headings_towards(start_xy: np.ndarray, goal_xy: np.ndarray,
                     keep: np.ndarray | None = None) -> np.ndarray:
    """Heading [rad] of each base pointing from its start to its goal, ``(4,)``; a base whose
    goal is its start (within 1e-12 m) keeps its heading ``keep[j]`` when given (a base at
    rest keeps its last heading, docs/model.md), else gets 0."""
    d = np.asarray(goal_xy) - np.asarray(start_xy)
    out = np.arctan2(d[:, 1], d[:, 0])
    if keep is not None:
        still = np.linalg.norm(d, axis=-1) < 1e-12
        out = np.where(still, np.asarray(keep, dtype=float), out)
    return out


def _place_obstacles(rng: np.random.Generator, preset: Preset, start_c: np.ndarray,
                     target_c: np.ndarray, keep_out: list[tuple[np.ndarray, float]]
                     ) -> list[np.ndarray] | None:
    """Rejection-sample the non-target obstacles between start and target (None on failure)."""
    sc = preset.scene
    _, ymin, _, ymax = sc.arena
    r = sc.obstacle_radius
    x_lo = start_c[0] + 0.5 * sc.start_side + 0.8
    x_hi = target_c[0] - 0.5 * sc.goal_side - 0.8
    placed = [np.array([target_c[0], target_c[1]])]
    n_other = sc.n_obstacles - 1
    n_corridor = (n_other + 1) // 2
    for k in range(n_other):
        for _ in range(500):
            x = rng.uniform(x_lo, x_hi)
            if k < n_corridor:  # near the straight line from start to target
                frac = (x - start_c[0]) / (target_c[0] - start_c[0])
                y_line = start_c[1] + frac * (target_c[1] - start_c[1])
                y = y_line + rng.uniform(-1.0, 1.0)
            else:
                y = rng.uniform(ymin + r + 0.3, ymax - r - 0.3)
            p = np.array([x, y])
            if not (ymin + r + 0.3 <= y <= ymax - r - 0.3):
                continue
            if any(np.linalg.norm(p - q) < 2 * r + sc.obstacle_gap for q in placed):
                continue
            if any(np.linalg.norm(p - c) < rad for c, rad in keep_out):
                continue
            placed.append(p)
            break
        else:
            return None
    return placed


@dataclass(frozen=True)
class Difficulty:
    """One graded task: how many obstacles (the target included) and how far the start
    formation's centre lies from the target [m] (``None``: the paper placement, the start near
    the arena's left end)."""

    n_obstacles: int | None  # None: the preset's SceneConfig.n_obstacles
    distance: tuple[float, float] | None


# difficulty level -> its scene; the last level is the paper task (the default everywhere)
DIFFICULTIES: tuple[Difficulty, ...] = (
    Difficulty(n_obstacles=1, distance=(0.5, 1.0)),  # the target only, the goal next door
    Difficulty(n_obstacles=1, distance=(2.5, 4.0)),  # the target only, a few metres
    Difficulty(n_obstacles=5, distance=None),  # half the obstacles, the paper distance
    Difficulty(n_obstacles=None, distance=None),  # the paper task: the preset's scene
)
MAX_DIFFICULTY = len(DIFFICULTIES) - 1


def check_difficulty(value: Any, name: str = "difficulty") -> int:
    """``value`` as a difficulty level in ``0 … MAX_DIFFICULTY``; ``ValueError`` naming
    ``name`` otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
            or not 0 <= value <= MAX_DIFFICULTY:
        raise ValueError(f"{name} = {value!r}: expected an integer in 0 … {MAX_DIFFICULTY} "
                         f"(0 the easiest, {MAX_DIFFICULTY} the paper task)")
    return int(value)


def generate_scenario(rng: np.random.Generator, preset: Preset | str = "paper",
                      max_tries: int = 200, difficulty: int | None = None) -> Scenario:
    """A random paper-style scenario (docs/model.md, *Scene of the paper preset*), valid by
    :func:`scenario_problems`.

    The start formation (a square of ``start_side``) lies near the arena's left end, the target
    obstacle near its right end with the goal formation (a square of ``goal_side``) centred on it;
    the other obstacles spread over the field between, half of them within 1 m of the straight
    line from start to target, so that straight paths are usually blocked. Bases start facing
    their goals; the end-effector starts above the start formation's centre and ends
    ``ee_goal_clearance`` above the target obstacle's top.

    ``difficulty`` (a level of :data:`DIFFICULTIES`; ``None``: the preset's scene, the paper
    task) sets the obstacle count and, for the easy levels, the start centre at a distance
    drawn from the level's range straight left of the target.
    """
    preset = get_preset(preset) if isinstance(preset, str) else preset
    level = None if difficulty is None else DIFFICULTIES[check_difficulty(difficulty)]
    if level is not None and level.n_obstacles is not None:
        preset = replace(preset, scene=replace(preset.scene, n_obstacles=level.n_obstacles))
    sc = preset.scene
    xmin, ymin, xmax, ymax = sc.arena
    height = ymax - ymin
    for _ in range(max_tries):
        start_c = np.array([xmin + rng.uniform(1.2, 1.8),
                            ymin + height * rng.uniform(0.35, 0.65)])
        target_c = np.array([xmax - rng.uniform(1.2, 1.8),
                             ymin + height * rng.uniform(0.35, 0.65)])
        if level is not None and level.distance is not None:
            start_c = target_c - [rng.uniform(*level.distance), 0.0]
        start = formation(start_c, sc.start_side)
        goal = formation(target_c, sc.goal_side)
        clear = preset.robot.base_radius + sc.obstacle_radius + 0.3
        keep_out = [(start_c, sc.start_side / np.sqrt(2) + clear)]
        keep_out += [(p, clear) for p in goal]
        centres = _place_obstacles(rng, preset, start_c, target_c, keep_out)
        if centres is None:
            continue
        order = rng.permutation(len(centres))
        obstacles = np.array([[*centres[i], sc.obstacle_radius, sc.obstacle_height]
                              for i in order])
        target = int(np.flatnonzero(order == 0)[0])
        bases_start = np.column_stack([start, headings_towards(start, goal)])
        ee_goal_z = sc.obstacle_height + sc.ee_goal_clearance + 0.5 * preset.robot.ee_size
        scn = Scenario(arena=np.array(sc.arena, dtype=float), obstacles=obstacles,
                       target_obstacle=target, bases_start=bases_start, bases_goal=goal,
                       ee_start=np.array([*start_c, sc.ee_start_height]),
                       ee_goal=np.array([*target_c, ee_goal_z]), preset=preset.name)
        if not scenario_problems(scn, preset):
            return scn
    raise RuntimeError(f"no valid scenario after {max_tries} tries; check SceneConfig")


def scenario_from_seed(seed: int, preset: Preset | str = "paper",
                       difficulty: int | None = None, name: str = "seed") -> Scenario:
    """The paper-style scenario of integer ``seed`` (same seed, same scenario), at
    ``difficulty`` (:func:`generate_scenario`); a bad seed is a ``ValueError`` naming it
    ``name`` (e.g. the env's ``options['scenario_seed']``)."""
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) \
            or not 0 <= seed <= MAX_SEED:
        raise ValueError(f"{name} = {seed!r}: expected an integer in [0, 2^64 - 1]")
    scn = generate_scenario(np.random.default_rng(int(seed)), preset, difficulty=difficulty)
    return Scenario(**{**scn.__dict__, "seed": int(seed)})


# -- validation ---------------------------------------------------------------------------

def _obstacle_problems(scn: Scenario) -> list[str]:
    out = []
    xmin, ymin, xmax, ymax = scn.arena
    if not (xmin < xmax and ymin < ymax):
        out.append(f"arena = {scn.arena.tolist()}: expected xmin < xmax and ymin < ymax")
    for q, (x, y, r, h) in enumerate(scn.obstacles):
        if r <= 0 or h <= 0:
            out.append(f"obstacle {q}: radius and height must be > 0, got r = {r}, h = {h}")
        if not (xmin <= x <= xmax and ymin <= y <= ymax):
            out.append(f"obstacle {q}: centre ({x:.3f}, {y:.3f}) outside the arena")
    for p in range(len(scn.obstacles)):
        for q in range(p + 1, len(scn.obstacles)):
            d = np.linalg.norm(scn.obstacles[p, :2] - scn.obstacles[q, :2])
            if d < scn.obstacles[p, 2] + scn.obstacles[q, 2]:
                out.append(f"obstacles {p} and {q} overlap (centres {d:.3f} m apart)")
    return out


def overlap_problems(label: str, bases: np.ndarray, radius: float) -> list[str]:
    """The pairs of bases ``(4, ≥2)`` [m] whose disks of ``radius`` r_m [m] touch or overlap.

    Eq. 2 with the paper's Table 1 (L_m = 0.38 m, r_m = 0.2 m) allows centres 0.38 m apart,
    where two bases would be inside each other: a state that no robot can take."""
    out = []
    for h, i in BASE_PAIRS:
        d = float(np.linalg.norm(bases[h, :2] - bases[i, :2]))
        if not d > 2.0 * radius:
            out.append(f"{label}: bases {h} and {i} overlap: centres {d:.3f} m apart, less "
                       f"than twice the base radius r_m = {radius:g} m")
    return out


def state_problems(label: str, bases: np.ndarray, ee: np.ndarray | None, scn: Scenario,
                   preset: Preset) -> list[str]:
    """Problems of one state (base poses ``(4, 3)``, end-effector ``(3,)`` or None for the
    bases only), each starting with ``label`` and naming the base / cable / obstacle and the
    constraint."""
    P = ee if ee is not None else np.mean(bases[:, :2], axis=0).tolist() + [1.0]
    m = state_margins(bases, np.asarray(P, dtype=float), preset.robot, preset.constraints,
                      scn.obstacles, scn.arena, with_wrench=ee is not None)
    out = []

    def say(name: str, what: str, value: float) -> None:
        info = CONSTRAINTS[name]
        out.append(f"{label}: {what} breaks eq. {info.eq} ({info.text}); "
                   f"margin {value:.3f} {info.unit}")

    for j in np.flatnonzero(m["arena"] < 0):
        say("arena", f"base {j}", m["arena"][j])
    for k in np.flatnonzero(m["base_separation"] <= 0):
        h, i = BASE_PAIRS[k]
        say("base_separation", f"bases {h} and {i}", m["base_separation"][k])
    for j, q in zip(*np.nonzero(m["base_obstacle"] <= 0), strict=True):
        say("base_obstacle", f"base {j} and obstacle {q}", m["base_obstacle"][j, q])
    if ee is None:
        return out
    for c, q in zip(*np.nonzero(m["cable_obstacle"] <= 0), strict=True):
        part = "the end-effector" if c == 8 else f"cable {c} (base {c // 2})"
        say("cable_obstacle", f"{part} and obstacle {q}", m["cable_obstacle"][c, q])
    for c in np.flatnonzero(m["cable_length"] < 0):
        say("cable_length", f"cable {c} (base {c // 2})", m["cable_length"][c])
    if m["wrench"] <= 0:
        say("wrench", "the end-effector position", float(m["wrench"]))
    return out


def scenario_problems(scn: Scenario, preset: Preset | None = None) -> list[str]:
    """Everything wrong with a scenario, as messages (empty when valid).

    Checks the obstacles (inside the arena, no overlaps), the start state (eq. 2, 3, 5–7 and the
    arena, with ``ee_start``) and the goal state (eq. 2, 3 and the arena; eq. 5–7 with ``ee_goal``
    when given, the bases facing along their straight start-to-goal direction), and that no two
    bases overlap at the start or the goal (:func:`overlap_problems`).
    """
    preset = preset or scn.resolve()
    out = _obstacle_problems(scn)
    if out:
        return out
    out += state_problems("start", scn.bases_start, scn.ee_start, scn, preset)
    out += overlap_problems("start", scn.bases_start, preset.robot.base_radius)
    goal_heading = headings_towards(scn.bases_start[:, :2], scn.bases_goal,
                                    keep=scn.bases_start[:, 2])
    goal = np.column_stack([scn.bases_goal, goal_heading])
    out += state_problems("goal", goal, scn.ee_goal, scn, preset)
    out += overlap_problems("goal", goal, preset.robot.base_radius)
    return out


def validate_scenario(scn: Scenario, preset: Preset | None = None) -> None:
    """Raise ``ValueError`` with the first problem (and a count of the others) if any."""
    problems = scenario_problems(scn, preset)
    if problems:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise ValueError(problems[0] + more)


# -- files --------------------------------------------------------------------------------

def save_scenario(path: str | os.PathLike[str], scn: Scenario) -> None:
    """Write ``scn`` as a ``mcdpr-scenario/1`` JSON file, atomically."""
    write_json_atomic(path, scn.to_dict())


def _scenario_of_plan(doc: dict[str, Any]) -> dict[str, Any]:
    """The scenario document of a plan document: its ``scenario`` block with the ``params`` the
    scenario keeps; ``ValueError`` naming the block that is missing or not an object."""
    block, params = doc.get("scenario"), doc.get("params") or {}
    if not isinstance(block, dict):
        raise ValueError("plan file: scenario: expected an object (the planned scenario)")
    if not isinstance(params, dict):
        raise ValueError("plan file: params: expected an object of parameter overrides")
    return {**block, "params": {k: v for k, v in params.items() if k in PARAM_FIELDS}}


def load_scenario(path: str | os.PathLike[str], validate: bool = True) -> Scenario:
    """Read a ``mcdpr-scenario/1`` file (or a plan file, whose ``scenario`` block is used).

    Every problem raises ``ValueError`` prefixed with the file name.
    """
    doc = read_json(path)
    try:
        if isinstance(doc, dict) and str(doc.get("schema", "")).startswith("mcdpr-plan/"):
            doc = _scenario_of_plan(doc)
        scn = Scenario.from_dict(doc)
        if validate:
            validate_scenario(scn)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    return scn
