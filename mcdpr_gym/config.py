"""Typed, frozen configuration of the robot, the constraints, the planner and the scene.

Every number carries its unit in a trailing comment. Values the paper (Xu, Kim, Park 2022) gives
are marked ``# Table 1`` or ``# paper``; every other value is our choice, explained in
``docs/model.md``. Bad values raise a ``ValueError`` naming the field and the allowed range.

Use :func:`get_preset` (``"paper"``) rather than building configs by hand; override single
values with :meth:`Preset.with_params`, whose keys are those of the plan file's ``params`` block.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

import numpy as np

GRAVITY = 9.81  # [m/s²]
N_BASES = 4
N_CABLES = 8


def _finite(owner: str, name: str, value: float) -> float:
    if isinstance(value, (str, bytes, bool)):  # "8.3" and True are not numbers here
        raise ValueError(f"{owner}.{name} = {value!r}: expected a number")
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name} = {value!r}: expected a number") from None
    if not math.isfinite(value):
        raise ValueError(f"{owner}.{name} = {value!r}: expected a finite number")
    return value


def _check_range(owner: str, name: str, value: float, lo: float = -math.inf,
                 hi: float = math.inf, lo_open: bool = False, hi_open: bool = False) -> None:
    value = _finite(owner, name, value)
    bad_lo = value <= lo if lo_open else value < lo
    bad_hi = value >= hi if hi_open else value > hi
    if bad_lo or bad_hi:
        left = "(" if lo_open else "["
        right = ")" if hi_open else "]"
        raise ValueError(f"{owner}.{name} = {value!r}: expected a value in {left}{lo}, {hi}{right}")


def _check_array(owner: str, name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{owner}.{name}: expected numbers of shape {shape}") from None
    if arr.shape != shape:
        raise ValueError(f"{owner}.{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{owner}.{name}: expected finite numbers, got {arr.tolist()}")
    return arr


def cube_corner_anchors(size: float) -> tuple[tuple[float, float, float], ...]:
    """Default anchor offsets ``b_ij`` [m] on a cube of side ``size`` [m], cable order ``2j + i``.

    Base ``j`` sits in the quadrant of angle ``225° + 90° j`` around the formation (the order used
    by :mod:`mcdpr_gym.scenario`): base 0 at (−, −), 1 at (+, −), 2 at (+, +), 3 at (−, +). Its
    lower cable (i = 0) goes to the lower corner on its side, its upper cable (i = 1) to the upper
    corner on its side. ``size = 0`` gives a point end-effector (all offsets zero).
    """
    half = size / 2.0
    signs = ((-1, -1), (1, -1), (1, 1), (-1, 1))
    return tuple(
        (sx * half, sy * half, sz * half) for sx, sy in signs for sz in (-1, 1)
    )


# Sanity bounds of the motion limits (a plausible MCDPR cannot exceed them); a limit must lie in
# (0, bound]. Units in the comments.
MOTION_LIMIT_BOUNDS: dict[str, float] = {
    "max_base_speed": 1.5,  # [m/s]
    "max_base_accel": 2.0,  # [m/s²]
    "max_turn_rate": 2.0 * math.pi,  # [rad/s]
    "max_turn_accel": 4.0 * math.pi,  # [rad/s²]
    "max_wheel_speed": 100.0,  # [rad/s]
    "max_wheel_accel": 200.0,  # [rad/s²]
    "max_ee_speed": 1.5,  # [m/s]
    "max_ee_accel": 3.0,  # [m/s²]
    "max_cable_speed": 2.0,  # [m/s]
}


@dataclass(frozen=True)
class RobotConfig:
    """Geometry, masses and tension limits of the MCDPR (four bases, eight cables).

    Base frame: origin on the lifting column's axis at ground level, x forward along the heading,
    z up. Contacts are ordered caster, left driven wheel, right driven wheel (counter-clockwise
    seen from above), as the paper's ``C_1j, C_2j, C_3j``.
    """

    base_radius: float = 0.2  # r_m [m], Table 1
    exit_heights: tuple[float, float] = (0.3, 1.5)  # h_1 < h_2 of A_1j, A_2j [m]
    base_mass: float = 40.0  # [kg]
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.36)  # g_j in the base frame [m]
    wheel_contacts: tuple[tuple[float, float], ...] = (
        (0.15, 0.0), (-0.08, 0.16), (-0.08, -0.16))  # C_1..3 in the base frame [m]
    column_radius: float = 0.03  # radius of a base's lifting column, up to h_2 [m]
    ee_size: float = 0.1  # side s_e of the end-effector cube [m]
    ee_mass: float = 0.4  # m_e [kg], paper
    ee_anchors: tuple[tuple[float, float, float], ...] | None = None  # b_ij [m]; None: corners
    t_min: float = 5.0  # minimum cable tension [N]
    t_max: float = 60.0  # maximum cable tension [N]
    gravity: float = GRAVITY  # [m/s²]
    # Motion limits (our choices, reasons in docs/model.md "Motion limits"): the planner's
    # timing, the env's action scaling and the expert's tracker all read these.
    wheel_radius: float = 0.05  # radius of the driven wheels [m]
    max_base_speed: float = 0.4  # forward speed of a base's column [m/s]
    max_base_accel: float = 0.3  # magnitude of a base's horizontal acceleration [m/s²]
    max_turn_rate: float = 1.5  # yaw rate of a base [rad/s]
    max_turn_accel: float = 3.0  # yaw acceleration of a base [rad/s²]
    max_wheel_speed: float = 12.0  # angular speed of a driven wheel [rad/s]
    max_wheel_accel: float = 8.0  # angular acceleration of a driven wheel [rad/s²]
    max_ee_speed: float = 0.4  # magnitude of the end-effector's velocity [m/s]
    max_ee_accel: float = 0.5  # magnitude of the end-effector's acceleration [m/s²]
    max_cable_speed: float = 0.5  # reel-in / pay-out speed of every winch [m/s]

    def __post_init__(self) -> None:
        owner = "RobotConfig"
        _check_range(owner, "base_radius", self.base_radius, 0.0, lo_open=True)
        h = _check_array(owner, "exit_heights", self.exit_heights, (2,))
        _check_range(owner, "exit_heights[0]", h[0], 0.0, lo_open=True)
        if not h[0] < h[1]:
            raise ValueError(
                f"{owner}.exit_heights = {list(self.exit_heights)}: expected 0 < h1 < h2")
        _check_range(owner, "base_mass", self.base_mass, 0.0, lo_open=True)
        com = _check_array(owner, "com_offset", self.com_offset, (3,))
        _check_range(owner, "com_offset[2]", com[2], 0.0)
        contacts = _check_array(owner, "wheel_contacts", self.wheel_contacts, (3, 2))
        if _signed_area(contacts) <= 0.0:
            raise ValueError(f"{owner}.wheel_contacts = {contacts.tolist()}: expected three "
                             "contacts in counter-clockwise order (caster, left, right)")
        if not _inside_triangle(com[:2], contacts):
            raise ValueError(f"{owner}.com_offset = {com.tolist()}: expected the centre of mass "
                             "to lie strictly inside the support triangle of wheel_contacts")
        _check_range(owner, "column_radius", self.column_radius, 0.0, float(self.base_radius))
        _check_range(owner, "ee_size", self.ee_size, 0.0)
        _check_range(owner, "ee_mass", self.ee_mass, 0.0, lo_open=True)
        if self.ee_anchors is not None:
            _check_array(owner, "ee_anchors", self.ee_anchors, (N_CABLES, 3))
        _check_range(owner, "t_min", self.t_min, 0.0)
        _check_range(owner, "t_max", self.t_max, 0.0, lo_open=True)
        if not self.t_min < self.t_max:
            raise ValueError(f"{owner}.t_min = {self.t_min!r}, t_max = {self.t_max!r}: "
                             "expected 0 <= t_min < t_max")
        _check_range(owner, "gravity", self.gravity, 0.0, lo_open=True)
        _check_range(owner, "wheel_radius", self.wheel_radius, 0.0, 0.5, lo_open=True)
        for name, hi in MOTION_LIMIT_BOUNDS.items():
            _check_range(owner, name, getattr(self, name), 0.0, hi, lo_open=True)

    @property
    def motion_limits(self) -> dict[str, float]:
        """The motion limits by field name (units in :data:`MOTION_LIMIT_BOUNDS`' comments)."""
        return {name: float(getattr(self, name)) for name in MOTION_LIMIT_BOUNDS}

    # -- derived arrays (fresh copies, safe to modify) ----------------------------------
    @property
    def anchors(self) -> np.ndarray:
        """Anchor offsets ``b_ij`` [m], shape (8, 3), cable order ``2j + i``."""
        src = self.ee_anchors if self.ee_anchors is not None else cube_corner_anchors(self.ee_size)
        return np.array(src, dtype=float)

    @property
    def heights(self) -> np.ndarray:
        """Exit-point heights [m] per cable, shape (8,): ``h_1, h_2, h_1, h_2, …``."""
        return np.tile(np.asarray(self.exit_heights, dtype=float), N_BASES)

    @property
    def contacts(self) -> np.ndarray:
        """Wheel contact points in the base frame [m], shape (3, 2)."""
        return np.array(self.wheel_contacts, dtype=float)

    @property
    def axle_offset(self) -> float:
        """How far [m] the base frame origin (the column) lies ahead of the driven wheels' axle
        (the midpoint of ``wheel_contacts`` 1 and 2): ``d`` of the differential drive."""
        return float(-np.mean(self.contacts[1:, 0]))

    @property
    def ee_weight(self) -> np.ndarray:
        """Gravity wrench on the end-effector ``m_e g`` [N], shape (3,)."""
        return np.array([0.0, 0.0, -self.ee_mass * self.gravity])

    @property
    def base_weight(self) -> float:
        """Weight of one base [N]."""
        return self.base_mass * self.gravity


@dataclass(frozen=True)
class ConstraintConfig:
    """Limits of the constraints eq. 2–6 (Table 1). All lengths in metres."""

    L_m: float = 0.38  # safety distance between two bases (eq. 2) [m], Table 1
    beta_max_deg: float = 90.0  # maximum turning angle between path segments (eq. 4) [deg], Table 1
    L_c: float = 0.05  # clearance of cables and end-effector to obstacles (eq. 5) [m], Table 1
    l_min: float = 0.5  # minimum cable length (eq. 6) [m], Table 1
    l_max: float = 4.0  # maximum cable length (eq. 6) [m], Table 1

    def __post_init__(self) -> None:
        owner = "ConstraintConfig"
        _check_range(owner, "L_m", self.L_m, 0.0)
        _check_range(owner, "beta_max_deg", self.beta_max_deg, 0.0, 180.0, lo_open=True)
        _check_range(owner, "L_c", self.L_c, 0.0)
        _check_range(owner, "l_min", self.l_min, 0.0)
        _check_range(owner, "l_max", self.l_max, 0.0, lo_open=True)
        if not self.l_min < self.l_max:
            raise ValueError(f"{owner}.l_min = {self.l_min!r}, l_max = {self.l_max!r}: "
                             "expected 0 <= l_min < l_max")

    @property
    def beta_max(self) -> float:
        """Maximum turning angle [rad]."""
        return math.radians(self.beta_max_deg)


MIN_GRID_STEP = 0.05  # finest end-effector grid [m]: finer, a waypoint's grid of some 10⁶ cells
# outruns the time limit, and at 1e-9 m one axis alone does not fit in memory
MAX_DT = 2.0  # longest time per path segment ΔT [s]: the timing grid grows with the duration


MAX_RESTART_AFTER = 10**9  # PlannerConfig.restart_after's upper bound [iterations]
# a work budget's upper bound [iterations]: far beyond any plan (10⁵ take seconds), and within
# the compiled loop's 64-bit counters
MAX_ITERATIONS = 10**12
ATTEMPT_ITERATIONS = 200_000  # one attempt's base search stops here (no --max-iterations)


@dataclass(frozen=True)
class PlannerConfig:
    """Parameters of the collaborative planner (Table 1 and the paper's text)."""

    eta: float = 0.2  # RRT step per base [m], paper
    r_c: float = 0.5  # RRT* neighbourhood radius [m], Table 1
    r_gc: float = 0.3  # goal-circle radius, also the goal tolerance [m], Table 1
    dt: float = 0.2  # time per path segment ΔT [s], paper
    goal_bias: float = 0.5  # goal probability of the fixed goal-bias variant [-], paper
    grid_step: float = 0.1  # end-effector grid spacing (Algorithm 4) [m]
    # robust margins (our choice, measured in PyBullet: docs/planner.md "Robust margins")
    tip_margin: float = 17.0  # every base kept this far from tipping, eq. 7 [N·m]
    clearance: float = 0.03  # bases kept this far beyond eq. 2 and eq. 3 [m]
    # the RRT's base checks keep this much more from the obstacles than the dense re-check, room
    # for the smoothed spline between the straight edges [m] (docs/planner.md "Edge room")
    edge_room: float = 0.005
    # 1: partial steps, an option of ours (off, 0, is the paper's Algorithm 1): when the joint
    # move check (eq. 2-4, arena) flags some bases' step, the RRT retries the step once with
    # those bases kept where they are (docs/planner.md "Partial steps (option)") [-]
    partial_steps: int = 0
    # restarts (ours; 0 is the paper's Algorithm 1, one tree): a base search that adds no vertex
    # in this many iterations gives up its tree, and the plan starts a new one from the start
    # formation (docs/planner.md "Restarts") [iterations]
    restart_after: int = 10_000

    def __post_init__(self) -> None:
        owner = "PlannerConfig"
        flag = self.partial_steps
        if isinstance(flag, bool) or not isinstance(flag, int) or flag not in (0, 1):
            raise ValueError(f"{owner}.partial_steps = {self.partial_steps!r}: expected 0 (off) "
                             "or 1 (on)")
        after = self.restart_after
        if isinstance(after, bool) or not isinstance(after, int) \
                or not 0 <= after <= MAX_RESTART_AFTER:
            raise ValueError(f"{owner}.restart_after = {after!r}: expected an integer number of "
                             f"iterations in [0, {MAX_RESTART_AFTER}] (0: no restarts)")
        for name in ("eta", "r_c", "r_gc"):
            _check_range(owner, name, getattr(self, name), 0.0, lo_open=True)
        _check_range(owner, "dt", self.dt, 0.0, MAX_DT, lo_open=True)
        _check_range(owner, "grid_step", self.grid_step, MIN_GRID_STEP)
        _check_range(owner, "goal_bias", self.goal_bias, 0.0, 1.0)
        _check_range(owner, "tip_margin", self.tip_margin, 0.0, 100.0)
        _check_range(owner, "clearance", self.clearance, 0.0, 0.5)
        _check_range(owner, "edge_room", self.edge_room, 0.0, 0.5)


@dataclass(frozen=True)
class SceneConfig:
    """How paper-style scenarios are generated (our choice; the paper gives no arena or radii)."""

    arena: tuple[float, float, float, float] = (0.0, 0.0, 10.0, 8.0)  # xmin, ymin, xmax, ymax [m]
    n_obstacles: int = 10  # including the target obstacle, paper
    obstacle_radius: float = 0.25  # r_o [m]
    obstacle_height: float = 0.4  # h_o [m], paper
    start_side: float = 1.4  # side of the square start formation [m]
    goal_side: float = 1.6  # side of the square goal formation around the target obstacle [m]
    obstacle_gap: float = 0.5  # minimum free gap between two obstacles [m]
    ee_start_height: float = 0.8  # end-effector start height [m]
    ee_goal_clearance: float = 0.1  # end-effector goal: cube bottom this far above the target [m]

    def __post_init__(self) -> None:
        owner = "SceneConfig"
        a = _check_array(owner, "arena", self.arena, (4,))
        if not (a[0] < a[2] and a[1] < a[3]):
            raise ValueError(f"{owner}.arena = {a.tolist()}: expected xmin < xmax and ymin < ymax")
        if not isinstance(self.n_obstacles, int) or isinstance(self.n_obstacles, bool) \
                or not 1 <= self.n_obstacles <= 100:
            raise ValueError(f"{owner}.n_obstacles = {self.n_obstacles!r}: "
                             "expected an integer in [1, 100]")
        for name in ("obstacle_radius", "obstacle_height", "start_side", "goal_side",
                     "ee_start_height"):
            _check_range(owner, name, getattr(self, name), 0.0, lo_open=True)
        _check_range(owner, "obstacle_gap", self.obstacle_gap, 0.0)
        _check_range(owner, "ee_goal_clearance", self.ee_goal_clearance, 0.0)


# Plan-file parameter names (docs/planner.md, "The plan file") -> (config attribute, field name).
PARAM_FIELDS: dict[str, tuple[str, str]] = {
    "L_m": ("constraints", "L_m"),
    "r_m": ("robot", "base_radius"),
    "beta_max_deg": ("constraints", "beta_max_deg"),
    "L_c": ("constraints", "L_c"),
    "l_min": ("constraints", "l_min"),
    "l_max": ("constraints", "l_max"),
    "t_min": ("robot", "t_min"),
    "t_max": ("robot", "t_max"),
    "exit_heights": ("robot", "exit_heights"),
    "ee_size": ("robot", "ee_size"),
    "ee_mass": ("robot", "ee_mass"),
    "ee_anchors": ("robot", "ee_anchors"),
    "base_mass": ("robot", "base_mass"),
    "com_offset": ("robot", "com_offset"),
    "wheel_contacts": ("robot", "wheel_contacts"),
    "gravity": ("robot", "gravity"),
    "eta": ("planner", "eta"),
    "r_c": ("planner", "r_c"),
    "r_gc": ("planner", "r_gc"),
    "dt": ("planner", "dt"),
    "goal_bias": ("planner", "goal_bias"),
    "grid_step": ("planner", "grid_step"),
    "tip_margin": ("planner", "tip_margin"),
    "clearance": ("planner", "clearance"),
    "edge_room": ("planner", "edge_room"),
    "partial_steps": ("planner", "partial_steps"),
    "restart_after": ("planner", "restart_after"),
    "wheel_radius": ("robot", "wheel_radius"),
    "column_radius": ("robot", "column_radius"),
    **{name: ("robot", name) for name in MOTION_LIMIT_BOUNDS},
}


def _as_tuple(value: Any) -> Any:
    if isinstance(value, (list, tuple, np.ndarray)):
        return tuple(_as_tuple(v) for v in value)
    return value


@dataclass(frozen=True)
class Preset:
    """A named, complete set of configurations."""

    name: str
    robot: RobotConfig = field(default_factory=RobotConfig)
    constraints: ConstraintConfig = field(default_factory=ConstraintConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)

    def to_params(self) -> dict[str, Any]:
        """The plan file's ``params`` block (JSON-ready; ``ee_anchors`` resolved)."""
        out: dict[str, Any] = {}
        for key, (part, name) in PARAM_FIELDS.items():
            value = getattr(getattr(self, part), name)
            if key == "ee_anchors":
                value = self.robot.anchors.tolist()
            elif isinstance(value, tuple):
                value = [list(v) if isinstance(v, tuple) else v for v in value]
            out[key] = value
        return out

    def with_params(self, params: dict[str, Any]) -> Preset:
        """A copy with plan-file ``params`` overridden; unknown keys raise ``ValueError``."""
        if not isinstance(params, dict):
            raise ValueError(f"params = {type(params).__name__}: expected a dict of parameter "
                             "overrides (name → value)")
        updates: dict[str, dict[str, Any]] = {"robot": {}, "constraints": {}, "planner": {}}
        for key, value in params.items():
            if key not in PARAM_FIELDS:
                raise ValueError(f"params.{key}: unknown parameter; expected one of "
                                 f"{', '.join(PARAM_FIELDS)}")
            part, name = PARAM_FIELDS[key]
            updates[part][name] = _as_tuple(value)
        return replace(
            self,
            robot=replace(self.robot, **updates["robot"]),
            constraints=replace(self.constraints, **updates["constraints"]),
            planner=replace(self.planner, **updates["planner"]),
        )

    def describe(self) -> dict[str, dict[str, Any]]:
        """All fields of all parts, for printing."""
        return {f.name: asdict(getattr(self, f.name)) for f in fields(self) if f.name != "name"}


def _signed_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def _inside_triangle(p: np.ndarray, tri: np.ndarray) -> bool:
    for k in range(3):
        e = tri[(k + 1) % 3] - tri[k]
        r = p - tri[k]
        if e[0] * r[1] - e[1] * r[0] <= 0.0:
            return False
    return True


PRESETS: dict[str, Preset] = {
    "paper": Preset(name="paper"),
    # the paper's strict feasibility: no tipping margin, no clearance, no room (its Table 2), and
    # its Algorithm 1 (no partial steps, one tree)
    "paper-exact": Preset(name="paper-exact",
                          planner=PlannerConfig(tip_margin=0.0, clearance=0.0, edge_room=0.0,
                                                partial_steps=0, restart_after=0)),
    # harder scene families of the paper's robot and planner (docs/learning.md, the learned
    # sampler's held-out families): more obstacles; more obstacles with narrow gaps between them
    "paper-dense": Preset(name="paper-dense", scene=SceneConfig(n_obstacles=16)),
    "paper-narrow": Preset(name="paper-narrow",
                           scene=SceneConfig(n_obstacles=14, obstacle_gap=0.15)),
}


def get_preset(name: str = "paper") -> Preset:
    """The preset called ``name``; ``ValueError`` listing the known names otherwise."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"preset {name!r}: unknown; expected one of {', '.join(PRESETS)}") \
            from None
