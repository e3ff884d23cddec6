"""Independent re-check of an ``mcdpr-plan/1`` file (docs/model.md, *Constraints*;
docs/planner.md, *The plan file*).

A second, deliberately plain implementation of the constraints, written from those two documents
alone: it imports nothing from ``mcdpr_gym`` or ``planners`` (only numpy, scipy,
json and math), loops over bases, cables and obstacles one at a time, and uses different
numerical methods from the package where it can:

* eq. 5, cable–obstacle: the distance from a point to a *solid* cylinder is convex in the point,
  so along a segment it is a convex function of the segment parameter; it is minimised with
  ``scipy.optimize.minimize_scalar`` (bounded Brent, ``xatol = 1e-10``) and compared with both
  end points. A cheap lower bound (horizontal distance from the segment's bounding box to the
  disc, vertical gap to the slab ``0 ≤ z ≤ h``) skips pairs that are farther than
  ``L_c + 0.5`` m.
* eq. 5, end-effector–obstacle: the axis-aligned cube and the upright cylinder are both products
  of a planar set (rectangle, disc) and an interval in z, so their distance is
  ``hypot(d_xy(rectangle, disc), d_z(interval, [0, h]))``, written out plainly.
* eq. 7: one ``scipy.optimize.linprog`` problem per state that maximises a margin ``s`` with
  ``t_min + s ≤ t ≤ t_max − s``, tipping moments ``M_n ≤ −s`` (N·m) and the equilibrium as
  equalities; feasible iff ``s* > 1e-9``. The moments are built from ``r × F`` about each support
  edge, with the cable force on the base ``−t u`` applied at the exit point ``A_ij``.

Conventions (docs/planner.md, *The plan file*): cable index ``2 j + i`` (i = 0 lower cable at
``exit_heights[0]``, i = 1 upper), exit points ``A_ij = (x_j, y_j, h_i)`` on the column axis,
anchors ``B_ij = P + b_ij``, unit vectors ``u_ij`` from ``B_ij`` to ``A_ij``. Lengths in metres,
angles in radians (``beta_max_deg`` in degrees), times in seconds, tensions in newtons.

What is checked: the structure (schema, fields, array shapes, consistent lengths, strictly
increasing times, finite numbers, ``success``), eq. 2, 3, 5, 6, 7 and the arena on every waypoint
and every trajectory sample, eq. 4 on the waypoints, that the trajectory starts at the
scenario's start and ends at its goal (within ``1e-6`` m), at rest, and — where ``params`` holds
the motion limits (docs/model.md, "Motion limits") — every limit, from difference quotients of
the samples (:func:`limit_violations`: a mean of a derivative never exceeds its maximum, so no
discretisation tolerance is needed).

"At rest" at an end of the trajectory: the end velocity is estimated by fitting
``x(t) = x_0 + v t + c t³`` to the three samples at that end (exact for a rest-to-rest onset,
``v = a = 0``, whose leading term is ``t³``, and for a constant-velocity start). The end is
reported as moving when ``|v| ≥ 0.05 m/s`` *and* ``|v| ≥ 0.25 ×`` the mean speed over the second
interval. The relative part is needed: at the package's sampling (waypoints every 0.2 s, 0.2 m
apart, samples every 0.05 s) a quintic spline with ``v = a = 0`` at the ends moves about 8 mm in
the first sample and the estimate comes out at 0.03–0.08 m/s (the t⁴, t⁵ terms), but always
below 0.15 of the speed reached just after; a trajectory that starts with its cruising speed has
a ratio near 1.
"""

from __future__ import annotations

import json
import math
from typing import Any

from scipy.optimize import linprog, minimize_scalar

SCHEMA = "mcdpr-plan/1"
N_BASES = 4
N_CABLES = 8
POS_TOL = 1e-6  # start/goal tolerance [m]
REST_SPEED = 0.05  # end speed below this is at rest [m/s]
REST_RATIO = 0.25  # ... or below this fraction of the speed over the next interval
MOVE_EPS = 1e-9  # a waypoint step shorter than this [m] is "not moving" (eq. 4)
SKIP_MARGIN = 0.5  # skip the eq. 5 minimisation when a lower bound exceeds L_c + this [m]
LP_EPS = 1e-9  # eq. 7 margin s* must exceed this

PARAM_KEYS = ("L_m", "r_m", "beta_max_deg", "L_c", "l_min", "l_max", "t_min", "t_max",
              "exit_heights", "ee_size", "ee_mass", "ee_anchors", "base_mass", "com_offset",
              "wheel_contacts", "gravity")
WAYPOINT_ROWS = {"t": (), "bases": (4, 3), "ee": (3,), "gamma_k": (), "gamma_s": (),
                 "tensions": (8,)}
WAYPOINT_REQUIRED = ("t", "bases", "ee")
TRAJECTORY_ROWS = {"t": (), "bases": (4, 3), "ee": (3,), "wheel_speeds": (4, 2)}
TRAJECTORY_REQUIRED = ("t", "bases", "ee")


# --- small 3-vector helpers (tuples of floats) -------------------------------------------------
def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _norm(a):
    return math.sqrt(_dot(a, a))


def _lerp(a, b, s):
    return (a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]), a[2] + s * (b[2] - a[2]))


def _rotate(theta, x, y):
    c, s = math.cos(theta), math.sin(theta)
    return (c * x - s * y, s * x + c * y)


# --- geometry ----------------------------------------------------------------------------------
def point_cylinder_distance(p, cyl) -> float:
    """Distance [m] from point ``p`` to the solid cylinder ``cyl = (x, y, r, h)``, 0 ≤ z ≤ h."""
    ox, oy, r, h = (float(v) for v in cyl)
    dr = max(math.hypot(p[0] - ox, p[1] - oy) - r, 0.0)
    dz = max(p[2] - h, -p[2], 0.0)
    return math.hypot(dr, dz)


def segment_cylinder_lower_bound(a, b, cyl) -> float:
    """A cheap lower bound [m] on the segment–cylinder distance (bounding box of the segment)."""
    ox, oy, r, h = (float(v) for v in cyl)
    dx = max(min(a[0], b[0]) - ox, ox - max(a[0], b[0]), 0.0)
    dy = max(min(a[1], b[1]) - oy, oy - max(a[1], b[1]), 0.0)
    dz = max(min(a[2], b[2]) - h, -max(a[2], b[2]), 0.0)
    return max(math.hypot(dx, dy) - r, dz, 0.0)


def segment_cylinder_distance(a, b, cyl) -> float:
    """Distance [m] from the segment ``a``–``b`` to the solid cylinder ``cyl = (x, y, r, h)``.

    ``d(s) = dist(a + s (b − a), cylinder)`` is convex on [0, 1] (distance to a convex set along
    a line), so a bounded scalar minimisation finds its minimum; the end points are evaluated too.
    """
    a = tuple(float(v) for v in a)
    b = tuple(float(v) for v in b)
    best = min(point_cylinder_distance(a, cyl), point_cylinder_distance(b, cyl))
    if best == 0.0 or _norm(_sub(b, a)) == 0.0:
        return best
    res = minimize_scalar(lambda s: point_cylinder_distance(_lerp(a, b, s), cyl),
                          bounds=(0.0, 1.0), method="bounded", options={"xatol": 1e-10})
    return min(best, float(res.fun))


def box_cylinder_distance(lo, hi, cyl) -> float:
    """Distance [m] from the axis-aligned box ``[lo, hi]`` to the solid cylinder ``cyl``.

    Box = rectangle × [lo_z, hi_z] and cylinder = disc × [0, h], so the squared distance is the
    planar rectangle–disc distance squared plus the gap between the z intervals squared.
    """
    ox, oy, r, h = (float(v) for v in cyl)
    qx = min(max(ox, lo[0]), hi[0])  # point of the rectangle closest to the disc centre
    qy = min(max(oy, lo[1]), hi[1])
    dxy = max(math.hypot(ox - qx, oy - qy) - r, 0.0)
    dz = max(lo[2] - h, -hi[2], 0.0)
    return math.hypot(dxy, dz)


def cables(params: dict[str, Any], bases, P):
    """Exit points ``A``, anchors ``B``, lengths [m] and unit vectors ``u`` (B → A), cable order
    ``2 j + i``; ``u`` is ``None`` for a zero-length cable."""
    h = params["exit_heights"]
    anchors = params["ee_anchors"]
    out = []
    for j in range(N_BASES):
        for i in range(2):
            k = 2 * j + i
            A = (float(bases[j][0]), float(bases[j][1]), float(h[i]))
            B = (P[0] + anchors[k][0], P[1] + anchors[k][1], P[2] + anchors[k][2])
            lvec = _sub(A, B)
            length = _norm(lvec)
            u = None if length < 1e-12 else (lvec[0] / length, lvec[1] / length, lvec[2] / length)
            out.append((A, B, length, u))
    return out


# --- eq. 7 -------------------------------------------------------------------------------------
def tipping_rows(params: dict[str, Any], bases, cab) -> list[tuple[dict[int, float], float]]:
    """For every base j and support edge n: the moment ``M = m0 + Σ_i coef[k] t_k`` [N·m] as
    ``(coef, m0)``, from ``e_n · (r × F)`` about the edge through ``c_n`` with direction ``e_n``."""
    W = float(params["base_mass"]) * float(params["gravity"])
    w = (0.0, 0.0, -W)
    gx, gy, gz = (float(v) for v in params["com_offset"])
    rows = []
    for j in range(N_BASES):
        x, y, theta = (float(v) for v in bases[j])
        contacts = []
        for cx, cy in params["wheel_contacts"]:
            rx, ry = _rotate(theta, float(cx), float(cy))
            contacts.append((x + rx, y + ry, 0.0))
        rgx, rgy = _rotate(theta, gx, gy)
        g = (x + rgx, y + rgy, gz)
        for n in range(3):
            c_n = contacts[n]
            edge = _sub(contacts[(n + 1) % 3], c_n)
            e = tuple(v / _norm(edge) for v in edge)
            m0 = _dot(e, _cross(_sub(g, c_n), w))
            coef = {}
            for i in range(2):
                k = 2 * j + i
                A, _B, _length, u = cab[k]
                force_per_newton = (-u[0], -u[1], -u[2])  # force of cable k on the base, per N
                coef[k] = _dot(e, _cross(_sub(A, c_n), force_per_newton))
            rows.append((coef, m0))
    return rows


def tension_margin(params: dict[str, Any], bases, P, tipping: bool = True) -> float:
    """The eq. 7 LP margin ``s*`` [N / N·m]: maximise s such that some t satisfies
    ``t_min + s ≤ t ≤ t_max − s``, ``Σ t_k u_k = (0, 0, m_e g)`` and (with ``tipping``)
    ``M_jn(t) ≤ −s`` for every base and edge. Feasible iff ``s* > 1e-9``; ``-inf`` when the LP
    has no solution at all (or a cable has zero length)."""
    P = tuple(float(v) for v in P)
    cab = cables(params, bases, P)
    if any(c[3] is None for c in cab):
        return -math.inf
    t_min, t_max = float(params["t_min"]), float(params["t_max"])
    S = N_CABLES  # index of s among the variables t_0 … t_7, s
    A_ub, b_ub = [], []
    for k in range(N_CABLES):
        row = [0.0] * (N_CABLES + 1)
        row[k], row[S] = -1.0, 1.0  # t_min + s <= t_k
        A_ub.append(row)
        b_ub.append(-t_min)
        row = [0.0] * (N_CABLES + 1)
        row[k], row[S] = 1.0, 1.0  # t_k + s <= t_max
        A_ub.append(row)
        b_ub.append(t_max)
    if tipping:
        for coef, m0 in tipping_rows(params, bases, cab):
            row = [0.0] * (N_CABLES + 1)
            for k, value in coef.items():
                row[k] = value
            row[S] = 1.0  # m0 + Σ coef t + s <= 0
            A_ub.append(row)
            b_ub.append(-m0)
    A_eq = [[cab[k][3][d] for k in range(N_CABLES)] + [0.0] for d in range(3)]
    b_eq = [0.0, 0.0, float(params["ee_mass"]) * float(params["gravity"])]
    cost = [0.0] * N_CABLES + [-1.0]
    res = linprog(cost, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=b_eq,
                  bounds=[(None, None)] * (N_CABLES + 1), method="highs")
    if res.status != 0:
        return -math.inf
    return float(res.x[S])


# --- one state ---------------------------------------------------------------------------------
def _check_bases(params, arena, obstacles, bases) -> list[str]:
    out = []
    L_m, r_m = float(params["L_m"]), float(params["r_m"])
    xy = [(float(b[0]), float(b[1])) for b in bases]
    for h in range(N_BASES):
        for j in range(h + 1, N_BASES):
            d = math.hypot(xy[h][0] - xy[j][0], xy[h][1] - xy[j][1])
            if not d > L_m:
                out.append(f"eq. 2 bases {h} and {j} distance {d:.3f} m <= L_m {L_m:g}")
    for j in range(N_BASES):
        for q, obs in enumerate(obstacles):
            d = math.hypot(xy[j][0] - obs[0], xy[j][1] - obs[1])
            if not d > r_m + obs[2]:
                out.append(f"eq. 3 base {j} – obstacle {q} distance {d:.3f} m "
                           f"<= r_m + r_o {r_m + obs[2]:g}")
    xmin, ymin, xmax, ymax = (float(v) for v in arena)
    for j in range(N_BASES):
        x, y = xy[j]
        if not (xmin + r_m <= x <= xmax - r_m and ymin + r_m <= y <= ymax - r_m):
            out.append(f"arena: base {j} at ({x:.3f}, {y:.3f}) with r_m {r_m:g} is not inside "
                       f"[{xmin:g}, {xmax:g}] × [{ymin:g}, {ymax:g}]")
    return out


def _check_clearance(params, obstacles, cab, P) -> list[str]:
    out = []
    L_c = float(params["L_c"])
    half = 0.5 * float(params["ee_size"])
    lo = (P[0] - half, P[1] - half, P[2] - half)
    hi = (P[0] + half, P[1] + half, P[2] + half)
    for q, obs in enumerate(obstacles):
        for k, (A, B, _length, _u) in enumerate(cab):
            if segment_cylinder_lower_bound(B, A, obs) > L_c + SKIP_MARGIN:
                continue
            d = segment_cylinder_distance(B, A, obs)
            if not d > L_c:
                out.append(f"eq. 5 cable {k} – obstacle {q} distance {d:.3f} m <= L_c {L_c:g}")
        d = box_cylinder_distance(lo, hi, obs)
        if not d > L_c:
            out.append(f"eq. 5 end-effector – obstacle {q} distance {d:.3f} m <= L_c {L_c:g}")
    return out


def column_violations(params, bases, P) -> list[str]:
    """The cube against every base's lifting column (``column_radius``, from the ground to the
    upper exit height), where ``params`` has a ``column_radius``: distance > ``L_c``."""
    if "column_radius" not in params:
        return []
    L_c, half = float(params["L_c"]), 0.5 * float(params["ee_size"])
    lo = (P[0] - half, P[1] - half, P[2] - half)
    hi = (P[0] + half, P[1] + half, P[2] + half)
    out = []
    for j in range(N_BASES):
        column = (bases[j][0], bases[j][1], float(params["column_radius"]),
                  float(params["exit_heights"][1]))
        d = box_cylinder_distance(lo, hi, column)
        if not d > L_c:
            out.append(f"eq. 5 end-effector – column of base {j} distance {d:.3f} m "
                       f"<= L_c {L_c:g}")
    return out


def _check_statics(params, bases, P, cab) -> list[str]:
    out = []
    l_min, l_max = float(params["l_min"]), float(params["l_max"])
    for k, (_A, _B, length, _u) in enumerate(cab):
        if not l_min <= length <= l_max:
            out.append(f"eq. 6 cable {k} length {length:.3f} m outside "
                       f"[l_min {l_min:g}, l_max {l_max:g}]")
    s = tension_margin(params, bases, P)
    if not s > LP_EPS:
        box = f"[{float(params['t_min']):g}, {float(params['t_max']):g}] N"
        if tension_margin(params, bases, P, tipping=False) > LP_EPS:
            why = f"tensions in {box} balance the end-effector, but each such choice tips a base"
        else:
            why = f"no tensions in {box} balance the end-effector"
        out.append(f"eq. 7 infeasible: {why} (LP margin {s:.3g})")
    return out


def check_state(params: dict[str, Any], arena, obstacles, bases, P) -> list[str]:
    """Violations of eq. 2, 3, 5, 6, 7 and the arena for one state (no prefix).

    ``bases`` (4 × [x, y, θ]) [m, rad], ``P`` end-effector position [m], ``obstacles`` rows
    ``[x, y, r, h]``, ``arena`` ``[xmin, ymin, xmax, ymax]``.
    """
    P = tuple(float(v) for v in P)
    obstacles = [tuple(float(v) for v in o) for o in obstacles]
    cab = cables(params, bases, P)
    return (_check_bases(params, arena, obstacles, bases)
            + _check_clearance(params, obstacles, cab, P)
            + column_violations(params, bases, P)
            + _check_statics(params, bases, P, cab))


def turning_violations(params: dict[str, Any], t, bases) -> list[str]:
    """Eq. 4 on the waypoints: each base's turn between consecutive moving steps < β_max."""
    beta = float(params["beta_max_deg"])
    out = []
    for j in range(N_BASES):
        last = None  # last direction of travel
        for k in range(len(bases) - 1):
            dx = float(bases[k + 1][j][0]) - float(bases[k][j][0])
            dy = float(bases[k + 1][j][1]) - float(bases[k][j][1])
            if math.hypot(dx, dy) <= MOVE_EPS:
                continue
            if last is not None:
                angle = math.degrees(math.atan2(abs(last[0] * dy - last[1] * dx),
                                                last[0] * dx + last[1] * dy))
                if not angle < beta:
                    out.append(f"waypoints[{k}] t={float(t[k]):.2f} s: eq. 4 base {j} turns "
                               f"{angle:.1f}° >= beta_max {beta:g}° (segment {k - 1}→{k} to "
                               f"{k}→{k + 1}, skipping rests)")
            last = (dx, dy)
    return out


# --- structure ---------------------------------------------------------------------------------
def _shape_ok(value, shape) -> bool:
    if not shape:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if not isinstance(value, list) or len(value) != shape[0]:
        return False
    return all(_shape_ok(v, shape[1:]) for v in value)


def _finite(value) -> bool:
    if isinstance(value, list):
        return all(_finite(v) for v in value)
    return math.isfinite(value)


def parse_block(name: str, data: Any, rows: dict, required: tuple) -> tuple[dict, list[str]]:
    """Check a waypoints/trajectory block; returns the block (or {} if unusable) and problems."""
    if not isinstance(data, dict):
        return {}, [f"{name}: expected an object"]
    errs = [f"{name}: missing field {key}" for key in required if key not in data]
    errs += [f"{name}: unknown field {key}" for key in data if key not in rows]
    n = len(data["t"]) if isinstance(data.get("t"), list) else None
    for key, shape in rows.items():
        if key not in data:
            continue
        value = data[key]
        if not isinstance(value, list):
            errs.append(f"{name}.{key}: expected an array")
            continue
        if n is not None and len(value) != n:
            errs.append(f"{name}.{key}: {len(value)} rows, expected {n} like {name}.t")
        bad = [r for r, row in enumerate(value) if not _shape_ok(row, shape)]
        if bad:
            errs.append(f"{name}.{key}[{bad[0]}]: expected a row of shape {shape or 'number'}")
        elif not _finite(value):
            errs.append(f"{name}.{key}: non-finite numbers")
    t = data.get("t") if isinstance(data.get("t"), list) else []
    for k in range(len(t) - 1):
        if _shape_ok(t[k], ()) and _shape_ok(t[k + 1], ()) and not t[k + 1] > t[k]:
            errs.append(f"{name}.t: not strictly increasing at [{k + 1}] "
                        f"({t[k]!r} then {t[k + 1]!r})")
            break
    return ({} if errs else data), errs


def _end_velocity(p, t):
    """Velocity [m/s] at sample 0 from ``x = x0 + v τ + c τ³`` through samples 0, 1, 2, and the
    mean speed over the second interval (``None`` with only two samples)."""
    h1 = t[1] - t[0]
    x1 = [p[1][d] - p[0][d] for d in range(len(p[0]))]
    if len(p) < 3:
        return math.sqrt(sum(v * v for v in x1)) / h1, None
    T2 = t[2] - t[0]
    x2 = [p[2][d] - p[0][d] for d in range(len(p[0]))]
    den = h1 * T2 * (T2 * T2 - h1 * h1)
    v = [(x1[d] * T2 ** 3 - x2[d] * h1 ** 3) / den for d in range(len(x1))]
    speed2 = math.sqrt(sum((x2[d] - x1[d]) ** 2 for d in range(len(x1)))) / (T2 - h1)
    return math.sqrt(sum(c * c for c in v)), speed2


def _rest_violations(traj: dict) -> list[str]:
    t = [float(v) for v in traj["t"]]
    if len(t) < 2:
        return []
    out = []
    n = min(3, len(t))
    ends = (("start", list(range(n))), ("end", [len(t) - 1 - m for m in range(n)]))
    for label, idx in ends:
        tau = [abs(t[i] - t[idx[0]]) for i in idx]
        tracks = [(f"base {j}", [traj["bases"][i][j][:2] for i in idx]) for j in range(N_BASES)]
        tracks.append(("end-effector", [traj["ee"][i] for i in idx]))
        for who, p in tracks:
            v, v2 = _end_velocity(p, tau)
            if v >= REST_SPEED and (v2 is None or v >= REST_RATIO * v2):
                nxt = "" if v2 is None else f", {v2:.3f} m/s over the next interval"
                out.append(f"trajectory {label}: {who} not at rest: end speed ≈ {v:.3f} m/s"
                           f"{nxt} (expected v = 0)")
    return out


def _endpoint_violations(scenario: dict, traj: dict) -> list[str]:
    out = []
    if not traj["t"]:
        return ["trajectory: empty"]
    checks = [("start", 0, scenario.get("bases_start"), scenario.get("ee_start")),
              ("end", -1, scenario.get("bases_goal"), scenario.get("ee_goal"))]
    for label, i, bases_ref, ee_ref in checks:
        if bases_ref is not None:
            for j in range(N_BASES):
                got = traj["bases"][i][j]
                d = math.hypot(got[0] - bases_ref[j][0], got[1] - bases_ref[j][1])
                if d > POS_TOL:
                    out.append(f"trajectory {label}: base {j} at ({got[0]:.6f}, {got[1]:.6f}), "
                               f"{d:.3g} m from the scenario's ({bases_ref[j][0]:.6f}, "
                               f"{bases_ref[j][1]:.6f})")
        if ee_ref is not None:
            got = traj["ee"][i]
            d = _norm(_sub(got, ee_ref))
            if d > POS_TOL:
                out.append(f"trajectory {label}: end-effector {d:.3g} m from the scenario's "
                           f"{list(ee_ref)}")
    return out + _rest_violations(traj)


def _scenario_problems(scenario: Any) -> list[str]:
    if not isinstance(scenario, dict):
        return ["scenario: expected an object"]
    errs = [f"scenario: missing field {k}" for k in ("arena", "obstacles", "bases_start",
                                                     "bases_goal", "ee_start")
            if k not in scenario]
    if errs:
        return errs
    shapes = {"arena": (4,), "bases_start": (4, 3), "bases_goal": (4, 2), "ee_start": (3,)}
    errs = [f"scenario.{k}: expected shape {s}" for k, s in shapes.items()
            if not _shape_ok(scenario[k], s)]
    if scenario.get("ee_goal") is not None and not _shape_ok(scenario["ee_goal"], (3,)):
        errs.append("scenario.ee_goal: expected [x, y, z] or null")
    obs = scenario["obstacles"]
    if not isinstance(obs, list) or not all(_shape_ok(o, (4,)) for o in obs):
        errs.append("scenario.obstacles: expected rows [x, y, r, h]")
    return errs


def _params_problems(params: Any) -> list[str]:
    if not isinstance(params, dict):
        return ["params: expected an object"]
    errs = [f"params: missing {k}" for k in PARAM_KEYS if k not in params]
    if errs:
        return errs
    shapes = {"exit_heights": (2,), "ee_anchors": (8, 3), "com_offset": (3,),
              "wheel_contacts": (3, 2)}
    return [f"params.{k}: expected shape {s}" for k, s in shapes.items()
            if not _shape_ok(params[k], s)]


def _structure(doc: Any) -> tuple[list[str], dict, dict]:
    """Structural problems, and the usable waypoints and trajectory blocks ({} if unusable)."""
    if not isinstance(doc, dict):
        return ["plan: expected a JSON object"], {}, {}
    errs = []
    if doc.get("schema") != SCHEMA:
        errs.append(f"plan: schema {doc.get('schema')!r}, expected {SCHEMA!r}")
    missing = [k for k in ("scenario", "params", "waypoints", "trajectory") if k not in doc]
    if missing:
        return errs + [f"plan: missing field {k}" for k in missing], {}, {}
    if doc.get("success") is not True:
        errs.append(f"plan: success is {doc.get('success')!r} (message {doc.get('message')!r})")
    errs += _scenario_problems(doc["scenario"]) + _params_problems(doc["params"])
    way, e1 = parse_block("waypoints", doc["waypoints"], WAYPOINT_ROWS, WAYPOINT_REQUIRED)
    traj, e2 = parse_block("trajectory", doc["trajectory"], TRAJECTORY_ROWS,
                           TRAJECTORY_REQUIRED)
    return errs + e1 + e2, way, traj


# --- motion limits (from the samples alone) -----------------------------------------------------
LIMIT_KEYS = ("wheel_radius", "max_base_speed", "max_base_accel", "max_turn_rate",
              "max_turn_accel", "max_wheel_speed", "max_wheel_accel", "max_ee_speed",
              "max_ee_accel", "max_cable_speed")
LIMIT_TOL = 1e-6  # relative
WHEEL_FD_TOL = 0.05  # the wheel speeds estimated from differences, relative


def _diff_quotients(t, x):
    """First and second difference quotients of samples ``x`` (lists of floats) at times ``t``.

    A first difference quotient is the mean of the velocity over its interval, a second one a
    (tent-)weighted mean of the acceleration over its two intervals: neither exceeds the true
    maximum, so they bound the limits with no discretisation tolerance.
    """
    n, d = len(t), len(x[0])
    v = [[(x[k + 1][i] - x[k][i]) / (t[k + 1] - t[k]) for i in range(d)] for k in range(n - 1)]
    a = [[2.0 * (v[k][i] - v[k - 1][i]) / (t[k + 1] - t[k - 1]) for i in range(d)]
         for k in range(1, n - 1)]
    return v, a


def _unwrap(angles):
    out = [float(angles[0])]
    for th in angles[1:]:
        d = float(th) - out[-1]
        out.append(out[-1] + d - 2.0 * math.pi * round(d / (2.0 * math.pi)))
    return out


def _cable_lengths(params, bases, P):
    out = []
    for j in range(N_BASES):
        for i in range(2):
            a = (bases[j][0], bases[j][1], params["exit_heights"][i])
            b = params["ee_anchors"][2 * j + i]
            out.append(_norm(_sub((P[0] + b[0], P[1] + b[1], P[2] + b[2]), a)))
    return out


def limit_violations(params: dict[str, Any], traj: dict) -> list[str]:
    """Every motion limit of ``params`` on the sampled trajectory (difference quotients)."""
    t = [float(v) for v in traj["t"]]
    if len(t) < 3:
        return []
    lim = {k: float(params[k]) for k in LIMIT_KEYS}
    series = {f"base {j}": [traj["bases"][k][j][:2] for k in range(len(t))] for j in range(4)}
    series["end-effector"] = [traj["ee"][k] for k in range(len(t))]
    limits = {"base": ("max_base_speed", "max_base_accel"),
              "end-effector": ("max_ee_speed", "max_ee_accel")}
    out = []

    def check(who, what, value, key, k, tol=LIMIT_TOL):
        if value > lim[key] * (1.0 + tol):
            out.append(f"trajectory t={t[k]:.2f} s: {who} {what} {value:.4g} exceeds "
                       f"params.{key} = {lim[key]:g}")

    for who, x in series.items():
        v, a = _diff_quotients(t, [list(p) for p in x])
        kv, ka = limits[who.split()[0]]
        k = max(range(len(v)), key=lambda m: _norm2(v[m]))
        check(who, "speed", math.sqrt(_norm2(v[k])), kv, k)
        k = max(range(len(a)), key=lambda m: _norm2(a[m]))
        check(who, "acceleration", math.sqrt(_norm2(a[k])), ka, k + 1)
    c = params["wheel_contacts"]
    track = math.hypot(c[1][0] - c[2][0], c[1][1] - c[2][1])
    for j in range(N_BASES):
        th = _unwrap([traj["bases"][k][j][2] for k in range(len(t))])
        w, dw = _diff_quotients(t, [[v] for v in th])
        k = max(range(len(w)), key=lambda m: abs(w[m][0]))
        check(f"base {j}", "turn rate", abs(w[k][0]), "max_turn_rate", k)
        k = max(range(len(dw)), key=lambda m: abs(dw[m][0]))
        check(f"base {j}", "turn acceleration", abs(dw[k][0]), "max_turn_accel", k + 1)
        for k in range(len(t) - 1):  # wheels from the differences, axle speed along the heading
            mid = 0.5 * (th[k] + th[k + 1])
            dx = [(traj["bases"][k + 1][j][i] - traj["bases"][k][j][i]) / (t[k + 1] - t[k])
                  for i in range(2)]
            fwd = math.cos(mid) * dx[0] + math.sin(mid) * dx[1]
            for sign in (-1.0, 1.0):
                ws = abs(fwd + sign * w[k][0] * track / 2.0) / lim["wheel_radius"]
                check(f"base {j}", "wheel speed (from differences)", ws, "max_wheel_speed", k,
                      WHEEL_FD_TOL)
    if "wheel_speeds" in traj:
        ws = max((abs(float(v)) for row in traj["wheel_speeds"] for b in row for v in b),
                 default=0.0)
        check("a wheel", "speed (plan file)", ws, "max_wheel_speed", 0)
        flat = [[float(v) for b in row for v in b] for row in traj["wheel_speeds"]]
        dw, _ = _diff_quotients(t, flat)
        k = max(range(len(dw)), key=lambda m: max(abs(v) for v in dw[m]))
        check("a wheel", "acceleration (plan file)", max(abs(v) for v in dw[k]),
              "max_wheel_accel", k)
    lengths = [_cable_lengths(params, traj["bases"][k], traj["ee"][k]) for k in range(len(t))]
    v, _ = _diff_quotients(t, lengths)
    for i in range(N_CABLES):
        k = max(range(len(v)), key=lambda m: abs(v[m][i]))
        check(f"cable {i}", "rate", abs(v[k][i]), "max_cable_speed", k)
    return out


def _norm2(v):
    return sum(c * c for c in v)


# --- entry points ------------------------------------------------------------------------------
def recheck_plan(doc: dict) -> list[str]:
    """All violations found in a ``mcdpr-plan/1`` document (empty list: the plan is OK).

    Structure first; when the scenario, params or a block cannot be read, the state checks of
    what cannot be read are skipped (the structural problem is reported instead).
    """
    errs, way, traj = _structure(doc)
    if not isinstance(doc, dict) or not all(k in doc for k in ("scenario", "params")):
        return errs
    if _scenario_problems(doc["scenario"]) or _params_problems(doc["params"]):
        return errs
    scenario, params = doc["scenario"], doc["params"]
    arena, obstacles = scenario["arena"], scenario["obstacles"]
    for name, block in (("waypoints", way), ("trajectory", traj)):
        for k in range(len(block.get("t", []))):
            where = f"{name}[{k}] t={float(block['t'][k]):.2f} s: "
            errs += [where + m for m in check_state(params, arena, obstacles,
                                                    block["bases"][k], block["ee"][k])]
    if way:
        errs += turning_violations(params, way["t"], way["bases"])
    if traj:
        errs += _endpoint_violations(scenario, traj)
        if any(k in params for k in LIMIT_KEYS):  # a plan timed within motion limits
            missing = [k for k in LIMIT_KEYS if k not in params]
            errs += [f"params: missing {k}" for k in missing]
            if not missing:
                errs += limit_violations(params, traj)
    return errs


def recheck_file(path) -> list[str]:
    """:func:`recheck_plan` of the JSON file at ``path``."""
    with open(path, encoding="utf-8") as fh:
        doc = json.load(fh)
    return recheck_plan(doc)
