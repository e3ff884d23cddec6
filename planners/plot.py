"""Figures of a plan (the paper's Fig. 5, 7, 8, 9 and 11), written as PNG files.

:func:`plot_plan` draws a :class:`mcdpr_gym.plan.Plan` into a folder; :func:`plot_plan_file`
does the same for a ``mcdpr-plan/1`` file. Figures are plain :class:`matplotlib.figure.Figure`
objects (no pyplot, no global state), rendered by the Agg canvas. Nothing else in the package
imports this module, so matplotlib is needed only when plotting.

Units: lengths in metres, time in seconds, speeds in m/s, wheel speeds in rad/s. Cable order
``2·j + i`` (cable i of base j, 0 = lower, 1 = upper). A failed or empty plan still gets the top
view (arena, obstacles, starts and goals); figures that need states are skipped.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.artist import Artist
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch, Rectangle
from mpl_toolkits.mplot3d.art3d import Line3DCollection

from mcdpr_gym.config import PARAM_FIELDS, Preset, get_preset
from mcdpr_gym.io import atomic_target
from mcdpr_gym.model.constraints import (
    base_obstacle_margin,
    base_separation_margin,
    cable_length_margin,
    cable_obstacle_margin,
)
from mcdpr_gym.model.geometry import anchor_points, exit_points
from mcdpr_gym.model.indices import cable_state, performance
from mcdpr_gym.plan import Plan, read_plan
from planners.smoothing import WHEEL_RADIUS, drive_wheel_speeds, track_width

BASE_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:purple")
OBSTACLE_COLOUR = "0.55"
TARGET_COLOUR = "tab:red"
LIMIT_STYLE = {"color": "red", "linestyle": "--", "linewidth": 1.2}
N_INSTANTS = 4  # cable snapshots in the 3-D view
GRID_STEP_RANGE = (0.02, 0.05)  # γ-map cell size bounds [m]
GRID_CELLS = 100  # target number of γ-map cells along the longer side

FIGURES = ("top_view.png", "view_3d.png", "velocity.png", "distances.png", "gamma_map.png",
           "wheel_speeds.png", "gamma.png")


@dataclass(frozen=True)
class States:
    """A time series of robot states: the dense trajectory, or the waypoints if it is empty."""

    t: np.ndarray  # (N,) [s]
    bases: np.ndarray  # (N, 4, 3) [m, rad]
    ee: np.ndarray  # (N, 3) [m]
    source: str  # "trajectory" or "waypoints"


# -- helpers ------------------------------------------------------------------------------

def plan_preset(plan: Plan) -> Preset:
    """The plan's preset with its recorded ``params`` applied (unknown keys ignored)."""
    params = {k: v for k, v in plan.params.items() if k in PARAM_FIELDS}
    return get_preset(plan.scenario.preset).with_params(params)


def plan_states(plan: Plan) -> States | None:
    """The dense trajectory if it has states, else the waypoints, else ``None``."""
    for source in ("trajectory", "waypoints"):
        block = getattr(plan, source)
        if len(block["t"]):
            return States(t=block["t"], bases=block["bases"], ee=block["ee"], source=source)
    return None


def _title(plan: Plan) -> str:
    """A short figure title: planner, seed and outcome."""
    outcome = "success" if plan.success else "failed"
    if not plan.success and plan.message:
        msg = plan.message if len(plan.message) <= 60 else plan.message[:57] + "..."
        outcome += f": {msg}"
    return f"{plan.planner} (seed {plan.seed}), {outcome}"


def _side_legend(ax) -> None:
    """Grid and a legend outside the axes on the right, clear of the curves."""
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)


def _save(fig: Figure, path: Path, dpi: int) -> Path:
    """Save ``fig`` as PNG at ``dpi``, atomically (a kill leaves the old file or the new one),
    and release its artists; return ``path``."""
    with atomic_target(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    fig.clear()
    return path


def instants(n: int, k: int = N_INSTANTS) -> np.ndarray:
    """Up to ``k`` sample indices spread evenly over ``n`` states, first and last included."""
    return np.unique(np.linspace(0, n - 1, min(k, n)).round().astype(int))


# -- Fig. 7: top view ---------------------------------------------------------------------

def _draw_obstacles_2d(ax, plan: Plan, safety: float) -> None:
    """Obstacles as filled discs (target highlighted and labelled), safety circles of radius
    ``r_o + safety`` [m] dashed."""
    for q, (x, y, r, _h) in enumerate(plan.scenario.obstacles):
        target = q == plan.scenario.target_obstacle
        colour = TARGET_COLOUR if target else OBSTACLE_COLOUR
        ax.add_patch(Circle((x, y), r, facecolor=colour, edgecolor="k", linewidth=0.6,
                            zorder=2))
        ax.add_patch(Circle((x, y), r + safety, fill=False, edgecolor=colour, linestyle="--",
                            linewidth=0.8, zorder=2))
        if target:
            ax.annotate("target", (x, y + r + safety), xytext=(0, 3),
                        textcoords="offset points", ha="center", va="bottom",
                        color=TARGET_COLOUR, fontsize=9, fontweight="bold")


def _draw_bases_2d(ax, plan: Plan, r_m: float) -> None:
    """Base discs of radius ``r_m`` [m] at start (circle marker, heading tick) and goal (star)."""
    scn = plan.scenario
    for j in range(4):
        c = BASE_COLOURS[j]
        (x, y, th), (gx, gy) = scn.bases_start[j], scn.bases_goal[j]
        for cx, cy in ((x, y), (gx, gy)):
            ax.add_patch(Circle((cx, cy), r_m, facecolor=c, alpha=0.2, edgecolor=c, zorder=3))
        ax.plot([x, x + r_m * np.cos(th)], [y, y + r_m * np.sin(th)], color=c, lw=1.2, zorder=4)
        ax.plot(x, y, "o", color=c, markeredgecolor="k", markersize=7, zorder=5)
        ax.plot(gx, gy, "*", color=c, markeredgecolor="k", markersize=12, zorder=5)


def _draw_paths_2d(ax, plan: Plan, states: States | None) -> None:
    """Each base's path in its colour with the waypoints as dots; the end-effector's ground
    projection black dashed."""
    wp = plan.waypoints["bases"]
    for j in range(4):
        c = BASE_COLOURS[j]
        if states is not None:
            ax.plot(states.bases[:, j, 0], states.bases[:, j, 1], color=c, lw=1.5, zorder=3)
        if len(wp):
            ax.plot(wp[:, j, 0], wp[:, j, 1], ".", color=c, markersize=3.5, zorder=4)
    if states is not None:
        ax.plot(states.ee[:, 0], states.ee[:, 1], "k--", lw=1.2, zorder=4)


def _top_view_legend(ax) -> None:
    """Proxy legend of the top view, outside the axes on the right."""
    handles: list[Artist] = [Line2D([], [], color=BASE_COLOURS[j], lw=1.5, label=f"base {j}")
                             for j in range(4)]
    handles += [
        Line2D([], [], ls="", marker=".", color="k", label="waypoints"),
        Line2D([], [], ls="", marker="o", color="w", markeredgecolor="k", label="start"),
        Line2D([], [], ls="", marker="*", color="w", markeredgecolor="k", markersize=11,
               label="goal"),
        Line2D([], [], color="k", ls="--", label="end-effector (ground)"),
        Patch(facecolor=OBSTACLE_COLOUR, edgecolor="k", label="obstacle"),
        Patch(facecolor=TARGET_COLOUR, edgecolor="k", label="target obstacle"),
        Line2D([], [], color=OBSTACLE_COLOUR, ls="--", label="safety circle $r_m + r_o$"),
    ]
    ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8,
              frameon=False)


def top_view(plan: Plan, states: States | None, robot_radius: float) -> Figure:
    """Fig. 7: arena, obstacles, safety circles, base and end-effector paths, seen from above."""
    xmin, ymin, xmax, ymax = plan.scenario.arena
    fig = Figure(figsize=(10.5, 6.5), layout="constrained")
    ax = fig.add_subplot()
    ax.add_patch(Rectangle((xmin, ymin), xmax - xmin, ymax - ymin, fill=False, edgecolor="k",
                           linewidth=1.5))
    _draw_obstacles_2d(ax, plan, robot_radius)
    _draw_paths_2d(ax, plan, states)
    _draw_bases_2d(ax, plan, robot_radius)
    pad = 0.03 * max(xmax - xmin, ymax - ymin)
    ax.set_xlim(xmin - pad, xmax + pad)
    ax.set_ylim(ymin - pad, ymax + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(f"Top view: {_title(plan)}", fontsize=10)
    ax.grid(True, alpha=0.3)
    _top_view_legend(ax)
    return fig


# -- 3-D view -----------------------------------------------------------------------------

def _draw_cylinders_3d(ax, plan: Plan, n_theta: int = 48) -> None:
    """Obstacles as cylinder surfaces with a top rim (target in its own colour)."""
    th = np.linspace(0.0, 2.0 * np.pi, n_theta)
    for q, (x, y, r, h) in enumerate(plan.scenario.obstacles):
        colour = TARGET_COLOUR if q == plan.scenario.target_obstacle else OBSTACLE_COLOUR
        X = x + r * np.cos(th)[None, :].repeat(2, 0)
        Y = y + r * np.sin(th)[None, :].repeat(2, 0)
        Z = np.array([[0.0], [h]]).repeat(n_theta, 1)
        ax.plot_surface(X, Y, Z, color=colour, alpha=0.9, linewidth=0, edgecolor="none",
                        antialiased=False, shade=True)
        ax.plot(X[1], Y[1], Z[1], color="k", lw=0.5)


def _draw_snapshot_3d(ax, bases: np.ndarray, P: np.ndarray, robot, colour, label: str) -> None:
    """The 8 cables ``a_ij → B_ij`` and the 4 columns of one state in ``colour``."""
    a = exit_points(bases, robot.heights)  # (8, 3)
    B = anchor_points(P, robot.anchors)  # (8, 3)
    ax.add_collection3d(Line3DCollection(np.stack([a, B], axis=1), colors=colour,
                                         linewidths=1.0, label=label))
    top = max(robot.exit_heights)
    for j in range(4):
        x, y = bases[j, :2]
        ax.plot([x, x], [y, y], [0.0, top], color=BASE_COLOURS[j], lw=2.5)
    ax.scatter(*P, color=colour, marker="s", s=25, edgecolor="k", depthshade=False)


def view_3d(plan: Plan, states: States, robot, z_stretch: float = 2.0) -> Figure:
    """Obstacles, base paths on the ground, the end-effector path and the cables at a few
    instants; the vertical axis is drawn ``z_stretch`` times longer than its true scale."""
    fig = Figure(figsize=(10.0, 6.5), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    _draw_cylinders_3d(ax, plan)
    for j in range(4):
        xy = states.bases[:, j, :2]
        ax.plot(xy[:, 0], xy[:, 1], np.zeros(len(xy)), color=BASE_COLOURS[j], lw=1.2,
                label=f"base {j}")
    ax.plot(*states.ee.T, "k-", lw=1.5, label="end-effector")
    idx = instants(len(states.t))
    colours = [_cmap_colour("plasma", 0.1 + 0.7 * k / max(len(idx) - 1, 1))
               for k in range(len(idx))]
    for k, n in enumerate(idx):
        _draw_snapshot_3d(ax, states.bases[n], states.ee[n], robot, colours[k],
                          f"cables, t = {states.t[n]:.1f} s")
    xmin, ymin, xmax, ymax = plan.scenario.arena
    ztop = max(max(robot.exit_heights), float(states.ee[:, 2].max()),
               float(plan.scenario.obstacles[:, 3].max())) + 0.2
    ax.set(xlim=(xmin, xmax), ylim=(ymin, ymax), zlim=(0.0, ztop),
           xlabel="x [m]", ylabel="y [m]", zlabel="z [m]")
    ax.set_box_aspect((xmax - xmin, ymax - ymin, z_stretch * ztop), zoom=1.25)
    ax.view_init(elev=28, azim=-65)
    fig.legend(*ax.get_legend_handles_labels(), loc="outside right upper", fontsize=8,
               frameon=False)
    ax.set_title(f"3-D view (z scale ×{z_stretch:g}): {_title(plan)}", fontsize=10)
    return fig


def _cmap_colour(name: str, x: float) -> tuple[float, float, float, float]:
    """The RGBA colour at ``x`` ∈ [0, 1] of the named colormap."""
    return colormaps[name](x)


# -- Fig. 8: velocities -------------------------------------------------------------------

def velocities(states: States) -> tuple[np.ndarray, np.ndarray]:
    """Base speeds ``(N, 4)`` and end-effector velocities ``(N, 3)`` [m/s] by finite differences."""
    v_bases = np.gradient(states.bases[:, :, :2], states.t, axis=0)
    v_ee = np.gradient(states.ee, states.t, axis=0)
    return np.linalg.norm(v_bases, axis=-1), v_ee


def velocity_figure(plan: Plan, states: States) -> Figure:
    """Fig. 8: base speeds and end-effector velocity components and norm over time."""
    speed, v_ee = velocities(states)
    fig = Figure(figsize=(9.0, 6.5), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    for j in range(4):
        ax1.plot(states.t, speed[:, j], color=BASE_COLOURS[j], label=f"base {j}")
    ax1.set_ylabel("base speed [m/s]")
    ax1.set_title(f"Velocities ({states.source}): {_title(plan)}", fontsize=10)
    for k, name in enumerate("xyz"):
        ax2.plot(states.t, v_ee[:, k], label=f"$v_{name}$")
    ax2.plot(states.t, np.linalg.norm(v_ee, axis=-1), "k", lw=1.5, label="$|v|$")
    ax2.set_ylabel("end-effector velocity [m/s]")
    ax2.set_xlabel("t [s]")
    ax1.set_ylim(bottom=0.0)
    for ax in (ax1, ax2):
        _side_legend(ax)
    return fig


# -- Fig. 9: distances --------------------------------------------------------------------

def distance_series(states: States, preset: Preset, obstacles: np.ndarray
                    ) -> dict[str, np.ndarray]:
    """Per-state minimum distances [m] of eq. 2, 3 and 5, each ``(N,)``.

    ``bases``: min distance between two bases (limit ``L_m``); ``base_obstacle``: min over bases
    and obstacles of ``‖m_j − o_q‖ − r_o`` (limit ``r_m``); ``cables`` and ``ee``: min clearance
    of the cables and of the cube to the obstacles (limit ``L_c``).
    """
    robot, lim = preset.robot, preset.constraints
    sep = base_separation_margin(states.bases, 0.0).min(axis=-1)
    obs = base_obstacle_margin(states.bases, obstacles, robot.base_radius).min(axis=(-1, -2))
    cs = cable_state(states.bases, states.ee, robot)
    clear = cable_obstacle_margin(cs, states.ee, robot, obstacles, 0.0)  # (N, 9, Q)
    return {"bases": sep, "base_obstacle": obs + robot.base_radius,
            "cables": clear[:, :8].min(axis=(-1, -2)), "ee": clear[:, 8].min(axis=-1),
            "L_m": np.float64(lim.L_m), "r_m": np.float64(robot.base_radius),
            "L_c": np.float64(lim.L_c)}


def distances_figure(plan: Plan, states: States, preset: Preset) -> Figure:
    """Fig. 9: the three distances of eq. 2, 3 and 5 over time against their limits."""
    d = distance_series(states, preset, plan.scenario.obstacles)
    t = states.t
    fig = Figure(figsize=(9.0, 8.0), layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    axes[0].plot(t, d["bases"], label="min $\\|m_h - m_j\\|$")
    axes[0].axhline(d["L_m"], **LIMIT_STYLE, label=f"$L_m$ = {d['L_m']:.2f} m")
    axes[0].set_ylabel("base–base [m]")
    axes[0].set_title(f"(a) eq. 2 ({states.source}): {_title(plan)}", fontsize=10)
    axes[1].plot(t, d["base_obstacle"], label="min $\\|m_j - o_q\\| - r_o$")
    axes[1].axhline(d["r_m"], **LIMIT_STYLE, label=f"$r_m$ = {d['r_m']:.2f} m")
    axes[1].set_ylabel("base–obstacle [m]")
    axes[1].set_title("(b) eq. 3", fontsize=10)
    axes[2].plot(t, d["cables"], label="cables")
    axes[2].plot(t, d["ee"], label="end-effector")
    axes[2].axhline(d["L_c"], **LIMIT_STYLE, label=f"$L_c$ = {d['L_c']:.2f} m")
    axes[2].set_ylabel("clearance to obstacles [m]")
    axes[2].set_title("(c) eq. 5", fontsize=10)
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        _side_legend(ax)
    return fig


# -- Fig. 5: γ map ------------------------------------------------------------------------

def gamma_grid(bases: np.ndarray, z: float, step: float | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Cell centres ``xs (nx,)``, ``ys (ny,)`` [m] over the bases' bounding box at height ``z``.

    The default step gives about :data:`GRID_CELLS` cells along the longer side, clipped to
    :data:`GRID_STEP_RANGE`.
    """
    lo, hi = bases[:, :2].min(axis=0), bases[:, :2].max(axis=0)
    if step is None:
        step = float(np.clip(np.max(hi - lo) / GRID_CELLS, *GRID_STEP_RANGE))
    nx, ny = (np.maximum(np.ceil((hi - lo) / step), 1).astype(int) + 1)
    return np.linspace(lo[0], hi[0], nx), np.linspace(lo[1], hi[1], ny)


def gamma_map(bases: np.ndarray, z: float, preset: Preset, obstacles: np.ndarray,
              chunk: int = 4096) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """γ over the horizontal grid of :func:`gamma_grid`, masked where eq. 5 or 6 fails.

    Returns ``xs``, ``ys`` [m] and a masked array ``(ny, nx)`` of γ.
    """
    robot, lim = preset.robot, preset.constraints
    xs, ys = gamma_grid(bases, z)
    X, Y = np.meshgrid(xs, ys)
    P = np.column_stack([X.ravel(), Y.ravel(), np.full(X.size, z)])
    gamma = performance(bases, P, robot)[2]
    ok = np.empty(len(P), dtype=bool)
    for k in range(0, len(P), chunk):
        Pk = P[k: k + chunk]
        cs = cable_state(bases, Pk, robot)
        eq5 = cable_obstacle_margin(cs, Pk, robot, obstacles, lim.L_c, cutoff=0.05)
        eq6 = cable_length_margin(cs.length, lim.l_min, lim.l_max)
        ok[k: k + chunk] = (eq5.min(axis=(-1, -2)) > 0) & (eq6.min(axis=-1) >= 0)
    return xs, ys, np.ma.masked_array(gamma, mask=~ok).reshape(X.shape)


def gamma_map_figure(plan: Plan, waypoint: int, preset: Preset) -> Figure:
    """Fig. 5: γ map at the end-effector height of ``waypoint``, infeasible cells grey."""
    bases = plan.waypoints["bases"][waypoint]
    P = plan.waypoints["ee"][waypoint]
    xs, ys, g = gamma_map(bases, float(P[2]), preset, plan.scenario.obstacles)
    fig = Figure(figsize=(7.5, 6.5), layout="constrained")
    ax = fig.add_subplot()
    ax.set_facecolor("0.8")  # masked cells show the background
    mesh = ax.pcolormesh(xs, ys, g, shading="nearest", cmap="viridis")
    fig.colorbar(mesh, ax=ax, label="γ = $γ_k + γ_s$")
    for q, (x, y, r, _h) in enumerate(plan.scenario.obstacles):
        colour = TARGET_COLOUR if q == plan.scenario.target_obstacle else "k"
        ax.add_patch(Circle((x, y), r, fill=False, edgecolor=colour, lw=1.0))
    for j in range(4):
        ax.plot(*bases[j, :2], "o", color=BASE_COLOURS[j], markeredgecolor="k", markersize=9,
                label=f"base {j}")
    ax.plot(*P[:2], "*", color="w", markeredgecolor="k", markersize=15, label="end-effector")
    pad = 0.1
    ax.set(xlim=(xs[0] - pad, xs[-1] + pad), ylim=(ys[0] - pad, ys[-1] + pad),
           xlabel="x [m]", ylabel="y [m]", aspect="equal")
    n = len(plan.waypoints["t"])
    ax.set_title(f"γ map at waypoint {waypoint} (of 0–{n - 1}), z = {P[2]:.2f} m; "
                 "grey: eq. 5 or 6 broken", fontsize=10)
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0.0, -0.1), ncol=5, frameon=False)
    return fig


# -- Fig. 11: wheel speeds ----------------------------------------------------------------

def wheel_speeds_from_states(t: np.ndarray, bases: np.ndarray, track: float,
                             wheel_radius: float = WHEEL_RADIUS) -> np.ndarray:
    """Left/right wheel speeds ``(N, 4, 2)`` [rad/s] of differential-drive bases.

    Forward speed ``v = ẋ cos θ + ẏ sin θ`` [m/s] and heading rate ``ω = θ̇`` [rad/s] by finite
    differences, turned into wheel speeds by :func:`planners.smoothing.drive_wheel_speeds` (track
    and wheel radius in metres).
    """
    vel = np.gradient(bases[:, :, :2], t, axis=0)
    th = np.unwrap(bases[:, :, 2], axis=0)
    v = vel[..., 0] * np.cos(th) + vel[..., 1] * np.sin(th)
    return drive_wheel_speeds(v, np.gradient(th, t, axis=0), track, wheel_radius)


def plan_wheel_speeds(plan: Plan, states: States, preset: Preset) -> tuple[np.ndarray, str]:
    """The plan's ``trajectory.wheel_speeds`` if present, else :func:`wheel_speeds_from_states`,
    with a note saying which."""
    ws = plan.trajectory.get("wheel_speeds")
    if states.source == "trajectory" and ws is not None and len(ws) == len(states.t):
        return ws, "from the plan"
    track, radius = track_width(preset.robot), preset.robot.wheel_radius
    note = f"computed: track {track:.2f} m, wheel radius {radius:.2f} m"
    return wheel_speeds_from_states(states.t, states.bases, track, radius), note


def wheel_speeds_figure(plan: Plan, states: States, preset: Preset) -> Figure:
    """Fig. 11: left and right wheel speeds of each base over time, one subplot per base."""
    ws, note = plan_wheel_speeds(plan, states, preset)
    fig = Figure(figsize=(10.0, 6.5), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True, sharey=True).ravel()
    for j, ax in enumerate(axes):
        ax.plot(states.t, ws[:, j, 0], color=BASE_COLOURS[j])
        ax.plot(states.t, ws[:, j, 1], color=BASE_COLOURS[j], ls="--")
        ax.set_title(f"base {j}", fontsize=10)
        ax.grid(True, alpha=0.3)
    for ax in axes[2:]:
        ax.set_xlabel("t [s]")
    for ax in axes[::2]:
        ax.set_ylabel("wheel speed [rad/s]")
    fig.suptitle(f"Wheel speeds ({note}): {_title(plan)}", fontsize=10)
    fig.legend(handles=[Line2D([], [], color="k", label="$v_l$ (left wheel)"),
                        Line2D([], [], color="k", ls="--", label="$v_r$ (right wheel)")],
               loc="outside lower center", ncol=2, fontsize=9, frameon=False)
    return fig


# -- γ along the waypoints ----------------------------------------------------------------

def gamma_figure(plan: Plan) -> Figure:
    """γ_k, γ_s and γ = γ_k + γ_s at the waypoints over time."""
    wp = plan.waypoints
    fig = Figure(figsize=(9.0, 4.5), layout="constrained")
    ax = fig.add_subplot()
    ax.plot(wp["t"], wp["gamma_k"], ".-", label="$γ_k$ (kinematic)")
    ax.plot(wp["t"], wp["gamma_s"], ".-", label="$γ_s$ (stability)")
    ax.plot(wp["t"], wp["gamma_k"] + wp["gamma_s"], "k.-", lw=1.5, label="γ")
    ax.axhline(plan.gamma_avg, color="k", ls=":", lw=1.0, label=f"mean γ = {plan.gamma_avg:.3f}")
    ax.set(xlabel="t [s]", ylabel="performance index [-]")
    ax.set_title(f"Performance along the waypoints: {_title(plan)}", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return fig


# -- entry points -------------------------------------------------------------------------

def check_waypoint(plan: Plan, waypoint: int | None) -> int | None:
    """The γ-map waypoint index (default the middle one); ``None`` if there are no waypoints."""
    n = len(plan.waypoints["t"])
    if n == 0:
        return None
    if waypoint is None:
        return n // 2
    if isinstance(waypoint, bool) or not isinstance(waypoint, (int, np.integer)) \
            or not -n <= waypoint < n:
        raise ValueError(f"waypoint = {waypoint!r}: expected an integer index in [0, {n - 1}], "
                         f"or in [{-n}, -1] from the end")
    return int(waypoint) % n


def plot_plan(plan: Plan, out_dir: str | os.PathLike[str], waypoint: int | None = None,
              dpi: int = 120) -> list[Path]:
    """Write the plan's figures as PNG files into ``out_dir`` (created if missing).

    Files (in this order, those that can be drawn): ``top_view.png`` (Fig. 7), ``view_3d.png``,
    ``velocity.png`` (Fig. 8), ``distances.png`` (Fig. 9), ``gamma_map.png`` (Fig. 5, at
    ``waypoint``, default the middle one), ``wheel_speeds.png`` (Fig. 11), ``gamma.png``. The
    state figures use the dense trajectory, or the waypoints when it is empty; a plan without
    states gets the top view only. Each file is written atomically, and those of the list that
    this plan does not draw are removed, so afterwards the folder holds this plan's figures only.
    Returns the paths written.
    """
    wp_index = check_waypoint(plan, waypoint)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    preset = plan_preset(plan)
    states = plan_states(plan)
    written = [_save(top_view(plan, states, preset.robot.base_radius), out / FIGURES[0], dpi)]
    if states is not None:
        written.append(_save(view_3d(plan, states, preset.robot), out / FIGURES[1], dpi))
    if states is not None and len(states.t) >= 2:
        written.append(_save(velocity_figure(plan, states), out / FIGURES[2], dpi))
        written.append(_save(distances_figure(plan, states, preset), out / FIGURES[3], dpi))
    if wp_index is not None:
        written.append(_save(gamma_map_figure(plan, wp_index, preset), out / FIGURES[4], dpi))
    if states is not None and len(states.t) >= 2:
        written.append(_save(wheel_speeds_figure(plan, states, preset), out / FIGURES[5], dpi))
    if wp_index is not None:
        written.append(_save(gamma_figure(plan), out / FIGURES[6], dpi))
    for name in FIGURES:  # figures of an earlier plan that this one does not have (a symbolic
        stale = out / name  # link is the user's, not an earlier figure: it stays)
        if stale not in written and stale.is_file() and not stale.is_symlink():
            stale.unlink()
    return written


def plot_plan_file(path: str | os.PathLike[str], out_dir: str | os.PathLike[str],
                   waypoint: int | None = None, dpi: int = 120) -> list[Path]:
    """Read a ``mcdpr-plan/1`` file and :func:`plot_plan` it; returns the paths written."""
    return plot_plan(read_plan(path), out_dir, waypoint=waypoint, dpi=dpi)
