"""The plan figures: every PNG written, readable and not blank; empty plans do not crash."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from mcdpr_gym.config import get_preset
from mcdpr_gym.model.indices import performance
from mcdpr_gym.plan import Plan
from mcdpr_gym.scenario import headings_towards, scenario_from_seed
from planners.plot import (
    FIGURES,
    check_waypoint,
    plan_preset,
    plan_states,
    plan_wheel_speeds,
    plot_plan,
    plot_plan_file,
    wheel_speeds_from_states,
)

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
Q = 30  # waypoints
DENSITY = 10  # dense samples per waypoint segment
DT = 0.2  # time per waypoint segment [s]


def _interpolate(t_dense: np.ndarray, t: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Linear interpolation of ``values (Q, ...)`` from times ``t`` to ``t_dense``."""
    flat = values.reshape(len(t), -1)
    cols = [np.interp(t_dense, t, flat[:, k]) for k in range(flat.shape[1])]
    return np.stack(cols, axis=-1).reshape((len(t_dense),) + values.shape[1:])


def synthetic_plan(seed: int = 0) -> Plan:
    """Bases moving straight from start to goal, the end-effector above their centroid at 0.8 m."""
    preset = get_preset()
    scn = scenario_from_seed(seed)
    s = np.linspace(0.0, 1.0, Q)[:, None, None]
    xy = (1.0 - s) * scn.bases_start[:, :2] + s * scn.bases_goal  # (Q, 4, 2)
    heading = np.broadcast_to(headings_towards(scn.bases_start[:, :2], scn.bases_goal), (Q, 4))
    bases = np.concatenate([xy, heading[..., None]], axis=-1)
    ee = np.column_stack([xy.mean(axis=1), np.full(Q, 0.8)])
    gk, gs, _ = performance(bases, ee, preset.robot)
    t = DT * np.arange(Q)
    t_dense = np.linspace(t[0], t[-1], (Q - 1) * DENSITY + 1)
    waypoints = {"t": t, "bases": bases, "ee": ee, "gamma_k": gk, "gamma_s": gs,
                 "tensions": np.zeros((Q, 8))}
    trajectory = {"t": t_dense, "bases": _interpolate(t_dense, t, bases),
                  "ee": _interpolate(t_dense, t, ee)}
    return Plan(planner="synthetic", scenario=scn, params=preset.to_params(), success=True,
                seed=seed, waypoints=waypoints, trajectory=trajectory)


def assert_png(path: Path) -> None:
    """``path`` is a PNG whose pixels are not all one colour."""
    assert path.read_bytes()[:8] == PNG_MAGIC, path
    img = imread(path)[..., :3]
    colours = np.unique(img.reshape(-1, 3), axis=0)
    assert len(colours) > 10, f"{path.name}: only {len(colours)} colours"


@pytest.fixture(scope="module")
def plan() -> Plan:
    return synthetic_plan()


@pytest.fixture(scope="module")
def written(plan, tmp_path_factory) -> list[Path]:
    return plot_plan(plan, tmp_path_factory.mktemp("figs"), dpi=60)


def test_all_figures_written(written):
    assert [p.name for p in written] == list(FIGURES)
    for p in written:
        assert_png(p)


def test_empty_failed_plan_writes_top_view(plan, tmp_path):
    empty = Plan(planner="synthetic", scenario=plan.scenario, params=plan.params,
                 success=False, message="no path found", seed=0)
    paths = plot_plan(empty, tmp_path, dpi=50)
    assert [p.name for p in paths] == ["top_view.png"]
    assert_png(paths[0])


def test_waypoints_only_plan(plan, tmp_path):
    partial = Plan(planner="synthetic", scenario=plan.scenario, params=plan.params,
                   success=False, message="stopped", seed=0,
                   waypoints={k: v[:5] for k, v in plan.waypoints.items()})
    paths = plot_plan(partial, tmp_path, waypoint=2, dpi=50)
    assert "top_view.png" in [p.name for p in paths]
    assert all(p.exists() for p in paths)


def test_bad_waypoint_index(plan, tmp_path):
    with pytest.raises(ValueError, match="waypoint"):
        plot_plan(plan, tmp_path, waypoint=Q)
    # the message gives the whole range: -1 (the last waypoint) is accepted
    with pytest.raises(ValueError, match=rf"in \[0, {Q - 1}\], or in \[{-Q}, -1\] from the end"):
        check_waypoint(plan, -Q - 1)
    assert check_waypoint(plan, -1) == Q - 1


def test_plot_plan_file(plan, tmp_path):
    path = tmp_path / "plan.json"
    plan.write(path)
    paths = plot_plan_file(path, tmp_path / "out", waypoint=0, dpi=50)
    assert [p.name for p in paths] == list(FIGURES)
    assert_png(tmp_path / "out" / "gamma_map.png")


def test_wheel_speeds_straight_and_turning():
    t = np.linspace(0.0, 2.0, 21)
    bases = np.zeros((21, 4, 3))
    bases[:, :, 0] = 0.5 * t[:, None]  # 0.5 m/s along x, heading 0
    ws = wheel_speeds_from_states(t, bases, track=0.32, wheel_radius=0.05)
    np.testing.assert_allclose(ws, 10.0)  # v / r = 0.5 / 0.05 rad/s, both wheels
    spin = np.zeros((21, 4, 3))
    spin[:, :, 2] = 1.0 * t[:, None]  # 1 rad/s on the spot
    ws = wheel_speeds_from_states(t, spin, track=0.32, wheel_radius=0.05)
    np.testing.assert_allclose(ws[..., 0], -3.2)  # ω·track/2 / r
    np.testing.assert_allclose(ws[..., 1], 3.2)


def test_wheel_speeds_taken_from_plan(plan):
    n = len(plan.trajectory["t"])
    given = np.full((n, 4, 2), 1.5)
    with_ws = Plan(planner="synthetic", scenario=plan.scenario, params=plan.params,
                   success=True, seed=0, waypoints=plan.waypoints,
                   trajectory={**plan.trajectory, "wheel_speeds": given})
    ws, note = plan_wheel_speeds(with_ws, plan_states(with_ws), plan_preset(with_ws))
    np.testing.assert_array_equal(ws, given)
    assert note == "from the plan"


def test_a_new_plan_replaces_every_figure_of_an_earlier_one(written, plan, tmp_path):
    for p in written:  # the full set of an earlier plan in the folder
        (tmp_path / p.name).write_bytes(p.read_bytes())
    empty = Plan(planner="synthetic", scenario=plan.scenario, params=plan.params,
                 success=False, message="no path found", seed=0)
    plot_plan(empty, tmp_path, dpi=50)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["top_view.png"]


def test_a_symbolic_link_in_a_stale_figure_s_place_stays(plan, tmp_path):
    """Clearing the figures this plan does not draw removed a symbolic link of that name too."""
    mine = tmp_path / "mine.png"
    mine.write_bytes(b"x")
    (tmp_path / "figs").mkdir()
    (tmp_path / "figs" / "velocity.png").symlink_to(mine)
    empty = Plan(planner="synthetic", scenario=plan.scenario, params=plan.params,
                 success=False, message="no path found", seed=0)
    plot_plan(empty, tmp_path / "figs", dpi=50)
    assert (tmp_path / "figs" / "velocity.png").is_symlink() and mine.read_bytes() == b"x"


def test_a_figure_is_written_atomically(plan, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    old = tmp_path / "top_view.png"
    old.write_bytes(b"the earlier figure")

    def killed_halfway(self, fname, **kwargs):
        Path(fname).write_bytes(PNG_MAGIC)  # part of a PNG, then the process dies
        raise KeyboardInterrupt

    monkeypatch.setattr(Figure, "savefig", killed_halfway)
    with pytest.raises(KeyboardInterrupt):
        plot_plan(plan, tmp_path, dpi=50)
    assert old.read_bytes() == b"the earlier figure"
    assert [p.name for p in tmp_path.iterdir()] == ["top_view.png"]  # no temporary left
