"""The ``Plan`` record and the ``mcdpr-plan/1`` file (SPEC §5).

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

from mcdpr_gym.io import read_json, write_json_atomic
from mcdpr_gym.scenario import Scenario

SCHEMA = "mcdpr-plan/1"

WAYPOINT_SHAPES: dict[str, tuple[int, ...]] = {
    "t": (), "bases": (4, 3), "ee": (3,), "gamma_k": (), "gamma_s": (), "tensions": (8,),
}
TRAJECTORY_SHAPES: dict[str, tuple[int, ...]] = {
    "t": (), "bases": (4, 3), "ee": (3,), "wheel_speeds": (4, 2),
}
TRAJECTORY_REQUIRED = ("t", "bases", "ee")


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
        """Parse a ``mcdpr-plan/1`` document; ``ValueError`` naming the field otherwise."""
        if not isinstance(doc, dict):
            raise ValueError("plan: expected a JSON object")
        if doc.get("schema") != SCHEMA:
            raise ValueError(f"schema = {doc.get('schema')!r}: expected {SCHEMA!r}")
        missing = [k for k in ("planner", "success", "scenario", "params", "waypoints",
                               "trajectory") if k not in doc]
        if missing:
            raise ValueError(f"plan: missing field(s) {', '.join(missing)}")
        if not isinstance(doc["params"], dict):
            raise ValueError("params: expected an object")
        stats = doc.get("stats") or {}
        timing = {}
        if stats.get("planning_time_s") is not None:
            timing["planning_time_s"] = float(stats["planning_time_s"])
        stats = {k: v for k, v in stats.items() if k != "planning_time_s"}
        scenario = Scenario.from_dict({**doc["scenario"], "seed": doc.get("seed")})
        return cls(planner=str(doc["planner"]), scenario=scenario, params=doc["params"],
                   success=bool(doc["success"]), message=str(doc.get("message", "")),
                   seed=doc.get("seed"), waypoints=doc["waypoints"],
                   trajectory=doc["trajectory"], stats=stats, timing=timing)


def read_plan(path: str | os.PathLike[str]) -> Plan:
    """Read a plan file; every problem raises ``ValueError`` prefixed with the file name."""
    doc = read_json(path)
    try:
        return Plan.from_dict(doc)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
