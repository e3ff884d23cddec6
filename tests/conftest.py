"""Shared fixtures: the paper preset and a few sensible robot states."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest

from mcdpr_gym.config import get_preset


@pytest.fixture(scope="session")
def preset():
    return get_preset("paper")


@pytest.fixture(scope="session")
def robot(preset):
    return preset.robot


def square_bases(side: float = 1.4, centre=(5.0, 4.0), heading: str | float = "in") -> np.ndarray:
    """Base poses (4, 3) of a square formation; heading 'in' faces the centre."""
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
    xy = np.asarray(centre) + 0.5 * side * signs
    if heading == "in":
        th = np.arctan2(-signs[:, 1], -signs[:, 0])
    else:
        th = np.full(4, float(heading))
    return np.column_stack([xy, th])


def random_states(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """n random plausible states: bases (n, 4, 3) around a centre, end-effector (n, 3) inside."""
    side = rng.uniform(0.9, 2.2, size=(n, 1, 1))
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
    xy = 0.5 * side * signs + rng.normal(0.0, 0.15, size=(n, 4, 2)) + [5.0, 4.0]
    th = rng.uniform(-np.pi, np.pi, size=(n, 4, 1))
    P = np.column_stack([rng.uniform(4.7, 5.3, n), rng.uniform(3.7, 4.3, n),
                         rng.uniform(0.4, 1.3, n)])
    return np.concatenate([xy, th], axis=-1), P


def busy_seconds(fn: Callable[[], Any]) -> tuple[Any, float]:
    """``fn()`` and the time it kept this process busy [s]: the smaller of its wall-clock time
    and the process's CPU time (all threads). On an idle machine that is the wall time; on a
    loaded one (other jobs on the cores) it is the CPU time, which the waits for a core do not
    inflate. A function that ignores its time limit keeps both high, so a bound on this still
    fails for it."""
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, min(time.perf_counter() - w0, time.process_time() - c0)
