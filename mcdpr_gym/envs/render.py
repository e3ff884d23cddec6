"""A top view of the robot drawn with NumPy alone (the kinematic envs' ``rgb_array``)."""

from __future__ import annotations

import numpy as np

BACKGROUND = (245, 245, 240)
OBSTACLE = (140, 140, 140)
TARGET = (215, 90, 50)
GOAL = (60, 170, 80)
BASE = (50, 115, 205)
CABLE = (90, 90, 90)
EE = (240, 190, 25)
MAX_EVERY = 1000  # a replay's video films at least every this many env steps (GIF frame times
# are 16-bit milliseconds: one frame per 6554 steps at 100 Hz overflowed them)
FRAME_LIMITS = {"width": (16, 1920), "height": (16, 1080)}  # frame size [px]; a replay's video
# keeps its frames in memory until it is written (~6 MB each at the largest)


def check_frame_size(width: int, height: int, prefix: str = "") -> None:
    """``ValueError`` naming ``prefix + "width"`` or ``"height"`` unless each is an integer
    within :data:`FRAME_LIMITS` [px]."""
    for name, value in (("width", width), ("height", height)):
        lo, hi = FRAME_LIMITS[name]
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) \
                or not lo <= value <= hi:
            raise ValueError(f"{prefix}{name} = {value!r}: expected an integer in [{lo}, {hi}] "
                             "pixels")


def _grid(arena: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray, float]:
    xmin, ymin, xmax, ymax = arena
    scale = min(width / (xmax - xmin), height / (ymax - ymin))  # pixels per metre
    x = xmin + (np.arange(width) + 0.5) / scale
    y = ymax - (np.arange(height) + 0.5) / scale
    return x[None, :], y[:, None], scale


def _disk(img: np.ndarray, X: np.ndarray, Y: np.ndarray,
          c: np.ndarray | tuple[float, float], r: float,
          color: tuple[int, int, int]) -> None:
    img[(X - c[0]) ** 2 + (Y - c[1]) ** 2 <= r * r] = color


def topview(arena: np.ndarray, obstacles: np.ndarray, target: int, goals: np.ndarray,
            bases: np.ndarray, ee: np.ndarray, r_m: float, width: int = 320, height: int = 256
            ) -> np.ndarray:
    """An ``(height, width, 3)`` uint8 image of the arena [m]: obstacles (the target in red),
    base goals (green), bases (blue, a line along the heading), the cables' ground tracks and the
    end-effector (yellow)."""
    X, Y, scale = _grid(np.asarray(arena, dtype=float), width, height)
    img = np.empty((height, width, 3), dtype=np.uint8)
    img[:] = BACKGROUND
    px = 1.0 / scale
    for q, (x, y, r, _) in enumerate(np.asarray(obstacles, dtype=float)):
        _disk(img, X, Y, (x, y), r, TARGET if q == target else OBSTACLE)
    for g in np.asarray(goals, dtype=float):
        _disk(img, X, Y, g, 2.5 * px, GOAL)
    for b in np.asarray(bases, dtype=float):
        for s in np.linspace(0.0, 1.0, 24):  # cable ground track from the base to the cube
            _disk(img, X, Y, b[:2] + s * (ee[:2] - b[:2]), 0.6 * px, CABLE)
    for b in np.asarray(bases, dtype=float):
        _disk(img, X, Y, b[:2], r_m, BASE)
        for s in np.linspace(0.0, r_m, 8):
            _disk(img, X, Y, b[:2] + s * np.array([np.cos(b[2]), np.sin(b[2])]), 1.2 * px,
                  (255, 255, 255))
    _disk(img, X, Y, ee[:2], max(0.06, 3 * px), EE)
    return img
