"""Tests of the exact segment/box/point distances to vertical cylinders.

Run by hand, ``python tests/model/test_collision.py`` prints timings for 10⁶ realistic
cable-segment–cylinder pairs (with the repository root on ``PYTHONPATH``).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mcdpr_gym.model.collision import (
    box_cylinder_distance,
    point_cylinder_distance,
    segment_cylinder_distance,
    segment_cylinder_lower_bound,
)

N_SAMPLES = 20_001  # points per segment in the brute-force reference

coord = st.floats(-3.0, 3.0, allow_nan=False, allow_infinity=False)
points = st.tuples(coord, coord, coord).map(np.array)
cylinders = st.tuples(
    st.floats(-2.0, 2.0), st.floats(-2.0, 2.0), st.floats(0.0, 1.5), st.floats(0.0, 2.0)
).map(np.array)


def sampled_segment_distance(p0: np.ndarray, p1: np.ndarray, cyl: np.ndarray) -> float:
    """Least point distance over ``N_SAMPLES`` evenly spaced points of the segment."""
    s = np.linspace(0.0, 1.0, N_SAMPLES)[:, None]
    return float(point_cylinder_distance(p0 + s * (p1 - p0), cyl).min())


# ---------------------------------------------------------------------------------------------
# Points
# ---------------------------------------------------------------------------------------------

CYL = np.array([1.0, -2.0, 0.5, 0.4])  # x, y, r, h


@pytest.mark.parametrize(
    ("p", "expected"),
    [
        ([1.0, -2.0, 0.2], 0.0),  # on the axis, inside
        ([1.3, -2.0, 0.4], 0.0),  # on the top face
        ([1.5, -2.0, 0.0], 0.0),  # on the bottom rim
        ([1.0, -2.0, 1.1], 0.7),  # above the top
        ([1.2, -1.9, -0.3], 0.3),  # below the bottom
        ([1.0, -1.2, 0.1], 0.3),  # beside
        ([1.0 + 0.8 * 0.6, -2.0 + 0.8 * 0.8, 0.8], 0.5),  # off the rim corner: 0.3, 0.4 → 0.5
    ],
)
def test_point_distance_known_values(p, expected):
    assert point_cylinder_distance(np.array(p), CYL) == pytest.approx(expected, abs=1e-12)


@given(points, cylinders)
def test_point_distance_is_zero_exactly_inside(p, cyl):
    d = point_cylinder_distance(p, cyl)
    rho = np.hypot(*(p[:2] - cyl[:2]))
    excess = max(rho - cyl[2], p[2] - cyl[3], -p[2])
    assert d >= 0.0
    if excess <= -1e-12:  # strictly inside: exactly 0
        assert d == 0.0
    elif excess >= 1e-12:  # outside: between the largest and √2 × the largest excess
        assert (1.0 - 1e-12) * excess <= d <= (1.0 + 1e-12) * np.sqrt(2.0) * excess
    else:  # on the surface, up to rounding
        assert d <= 2e-12


# ---------------------------------------------------------------------------------------------
# Segments
# ---------------------------------------------------------------------------------------------


@settings(deadline=None)
@given(points, points, cylinders)
def test_segment_distance_matches_dense_sampling(p0, p1, cyl):
    d = float(segment_cylinder_distance(p0, p1, cyl))
    sampled = sampled_segment_distance(p0, p1, cyl)
    lipschitz_gap = np.linalg.norm(p1 - p0) / (N_SAMPLES - 1)
    assert d >= 0.0
    assert d <= sampled + 1e-9
    assert d >= sampled - lipschitz_gap - 1e-9


@settings(deadline=None)
@given(points, points, cylinders, st.floats(1e-6, 1e-2))
def test_segment_distance_respects_tol(p0, p1, cyl, tol):
    exact = float(segment_cylinder_distance(p0, p1, cyl))
    coarse = float(segment_cylinder_distance(p0, p1, cyl, tol=tol))
    assert exact - 1e-10 <= coarse <= exact + tol + 1e-10


@given(points, points, cylinders)
def test_lower_bound_is_below_exact(p0, p1, cyl):
    lb = float(segment_cylinder_lower_bound(p0, p1, cyl))
    assert 0.0 <= lb <= float(segment_cylinder_distance(p0, p1, cyl)) + 1e-12


@given(points, cylinders)
def test_zero_length_segment_is_point_distance(p, cyl):
    expected = point_cylinder_distance(p, cyl)
    assert segment_cylinder_distance(p, p, cyl) == pytest.approx(expected, abs=1e-12)
    assert segment_cylinder_lower_bound(p, p, cyl) == pytest.approx(expected, abs=1e-12)


@settings(deadline=None)
@given(
    st.lists(st.tuples(points, points, cylinders), min_size=1, max_size=20),
    st.floats(0.0, 3.0),
)
def test_cutoff_is_exact_below_cutoff(pairs, cutoff):
    p0, p1, cyl = (np.stack(c) for c in zip(*pairs, strict=True))
    exact = segment_cylinder_distance(p0, p1, cyl)
    cut = segment_cylinder_distance(p0, p1, cyl, cutoff=cutoff)
    below = exact <= cutoff
    np.testing.assert_array_equal(cut[below], exact[below])
    assert np.all(cut[~below] <= exact[~below] + 1e-12)
    assert np.all(cut[~below] > cutoff)


@pytest.mark.parametrize(
    ("p0", "p1"),
    [
        ([-3.0, -2.0, 0.2], [3.0, -2.0, 0.2]),  # horizontal, through the axis
        ([1.0, -5.0, -1.0], [1.0, 1.0, 1.5]),  # sloped, through the axis
        ([1.0, -2.0, -1.0], [1.0, -2.0, 2.0]),  # along the axis
        ([1.2, -2.1, 0.1], [1.1, -2.0, 0.3]),  # wholly inside
        ([1.5, -4.0, 0.4], [1.5, 0.0, 0.4]),  # tangent to the top rim
        ([-1.0, -2.0, 1.4], [1.4, -2.0, 0.2]),  # enters through the top
    ],
)
def test_segment_meeting_cylinder_gives_zero(p0, p1):
    assert segment_cylinder_distance(np.array(p0), np.array(p1), CYL) == 0.0


def test_segment_over_the_top():
    p0, p1 = np.array([-3.0, -2.1, 0.7]), np.array([4.0, -1.9, 0.7])
    assert segment_cylinder_distance(p0, p1, CYL) == pytest.approx(0.3, abs=1e-12)


def test_sloped_segment_nearest_to_the_rim():
    """In the plane y = y_c the nearest set is the rim corner (r, h): distance (K − r − h)/√2."""
    x_c, y_c, r, h = CYL
    k = r + h + 1.0  # line x' + z = k with x' = x − x_c
    p0 = np.array([x_c - 3.0, y_c, k + 3.0])
    p1 = np.array([x_c + 5.0, y_c, k - 5.0])
    expected = 1.0 / np.sqrt(2.0)
    assert segment_cylinder_distance(p0, p1, CYL) == pytest.approx(expected, abs=1e-10)
    assert segment_cylinder_lower_bound(p0, p1, CYL) < expected - 0.1  # the search is needed


def test_segment_distance_broadcasts():
    rng = np.random.default_rng(0)
    n = 7
    p0 = rng.uniform(-2.0, 2.0, (n, 8, 1, 3))
    p1 = rng.uniform(-2.0, 2.0, (n, 8, 1, 3))
    cyl = rng.uniform([-2.0, -2.0, 0.0, 0.0], [2.0, 2.0, 1.0, 1.0], (10, 4))
    d = segment_cylinder_distance(p0, p1, cyl)
    lb = segment_cylinder_lower_bound(p0, p1, cyl)
    assert d.shape == lb.shape == (n, 8, 10)
    for i, j, k in np.ndindex(d.shape):
        single = segment_cylinder_distance(p0[i, j, 0], p1[i, j, 0], cyl[k])
        assert d[i, j, k] == pytest.approx(single, abs=1e-10)
    assert point_cylinder_distance(p0, cyl).shape == (n, 8, 10)
    assert box_cylinder_distance(p0, 0.1, cyl).shape == (n, 8, 10)


def test_bad_shapes_raise():
    with pytest.raises(ValueError):
        segment_cylinder_distance(np.zeros(2), np.zeros(3), CYL)
    with pytest.raises(ValueError):
        point_cylinder_distance(np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError):
        segment_cylinder_distance(np.zeros(3), np.zeros(3), CYL, tol=0.0)


# ---------------------------------------------------------------------------------------------
# Boxes
# ---------------------------------------------------------------------------------------------

BOX_CYL = np.array([0.0, 0.0, 1.0, 1.0])


@pytest.mark.parametrize(
    ("center", "half", "expected"),
    [
        ([3.0, 0.0, 0.5], 0.5, 1.5),  # beside
        ([0.2, -0.1, 2.0], 0.5, 0.5),  # above
        ([0.0, 0.0, -1.0], [2.0, 2.0, 0.25], 0.75),  # below, wider than the cylinder
        ([1.2, 0.3, 0.9], 0.5, 0.0),  # overlapping
        ([0.0, 0.0, 0.5], 3.0, 0.0),  # containing
        ([2.0, 2.0, 0.2], 0.5, np.sqrt(4.5) - 1.0),  # box corner near the rim
        ([2.0, 2.0, 2.0], 0.5, np.hypot(np.sqrt(4.5) - 1.0, 0.5)),  # and above it
    ],
)
def test_box_distance_known_values(center, half, expected):
    d = box_cylinder_distance(np.array(center), half, BOX_CYL)
    assert d == pytest.approx(expected, abs=1e-12)


@given(points, st.tuples(*3 * [st.floats(0.0, 1.0)]).map(np.array), cylinders)
def test_box_distance_matches_dense_grid(center, half, cyl):
    m = 21
    axes = [np.linspace(c - e, c + e, m) for c, e in zip(center, half, strict=True)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    grid_min = float(point_cylinder_distance(grid, cyl).min())
    half_cell = np.linalg.norm(half / (m - 1))  # every box point is this close to the grid
    d = float(box_cylinder_distance(center, half, cyl))
    assert d >= 0.0
    assert d <= grid_min + 1e-12
    assert d >= grid_min - half_cell - 1e-12


# ---------------------------------------------------------------------------------------------
# Timing, by hand
# ---------------------------------------------------------------------------------------------


def _timing_report(n: int = 12_500, repeats: int = 3) -> None:
    """Time ``n × 8`` cable segments against 10 cylinders (10⁶ pairs for the default ``n``)."""
    import time

    rng = np.random.default_rng(1)
    centre = np.column_stack([rng.uniform(0, 10, n), rng.uniform(0, 8, n)])
    corners = 0.5 * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]])
    bases = centre[:, None, :] + corners + rng.normal(0, 0.05, (n, 4, 2))
    exits = np.concatenate(
        [np.repeat(bases, 2, axis=1), np.broadcast_to(np.tile([0.3, 1.5], 4), (n, 8))[..., None]],
        axis=-1,
    )
    ee = np.column_stack([centre + rng.normal(0, 0.15, (n, 2)), rng.uniform(0.6, 1.0, n)])
    anchors = ee[:, None, :] + rng.uniform(-0.05, 0.05, (n, 8, 3))
    cyl = np.column_stack(
        [rng.uniform(0, 10, 10), rng.uniform(0, 8, 10), np.full(10, 0.25), np.full(10, 0.4)]
    )
    p0, p1 = exits[:, :, None, :], anchors[:, :, None, :]
    runs = {
        "lower bound": lambda: segment_cylinder_lower_bound(p0, p1, cyl),
        "cutoff=0.05": lambda: segment_cylinder_distance(p0, p1, cyl, cutoff=0.05),
        "cutoff=inf": lambda: segment_cylinder_distance(p0, p1, cyl),
    }
    for name, run in runs.items():
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            d = run()
            times.append(time.perf_counter() - start)
        print(f"{name:12s} {d.size:,} pairs: best of {repeats} {min(times) * 1e3:7.1f} ms")


if __name__ == "__main__":
    _timing_report()
