"""The RRT's inner loop compiled: sample, nearest, steer, move and turn checks, choose parent,
witness.

:meth:`planners.rrt.BaseRRT.solve` runs these when the sampler is one of the built-in ones
(uniform, goal-bias, adaptive) and the kernels are enabled (``MCDPR_KERNELS`` unset); the Python
loop of that module stays the reference and gives the same plans, byte for byte (the random
draws come from the same ``numpy.random.Generator``, whose state numba shares).

:func:`grow` runs iterations, with their end-effector witnesses (eq. 5–7,
:func:`witness_alg1`), and appends the vertices to the tree's arrays, until all bases arrive, a
chunk of iterations ends (so that the caller can look at the clock), the arrays are full or the
iteration cap is reached. Units: metres; the arithmetic mirrors :mod:`planners.rrt` and
:mod:`planners.samplers` operation for operation, so that both paths round alike.
"""

from __future__ import annotations

import math

import numpy as np

from mcdpr_gym.model.kernels import (
    _jit,
    ee_feasible_eq5_7,
    ee_scratch,
    move_violations_eq2_3,
    point_segment_distance_2d,
    pose_levers_eq12_13,
    turn_violations_eq4,
)
from planners.samplers import AdaptiveSampler, GoalBiasSampler, MixtureSampler, UniformSampler

UNIFORM, GOAL_BIAS, ADAPTIVE = 0, 1, 2  # sampler kinds
# grow()'s outcomes
CHUNK_DONE, ARRIVED, ITERATIONS_DONE, FULL = 0, 1, 2, 3
# slots of grow()'s integer state vector
IT, FRONTIER, LO, N, CHECKS, EE_CHECKS, GROWN = range(7)
STATE_SIZE = 7
SNAP = 0.5  # as planners.rrt.SNAP
ROUTE_FAILS = 3  # as planners.rrt.ROUTE_FAILS
# slots of walk_route()'s integer state vector: the next route point, the failed steps in a row
# and the chain's last vertex
NEXT, FAILED, TIP = range(3)
WITNESS_HEIGHTS = (0.6, 0.8, 1.0, 0.45, 1.2)  # [m] above the formation's centre, tried in turn
GRID_HEIGHTS = (0.7, 1.0, 0.5, 1.3)  # [m] of the 3 × 3 × 4 grid tried when those fail


@_jit
def edge_cost_eq15(M0, M1):
    """Eq. 15 for one edge: the summed distance [m] the four bases travel, ``M (4, 2)``."""
    total = 0.0
    for j in range(4):
        dx, dy = M1[j, 0] - M0[j, 0], M1[j, 1] - M0[j, 1]
        total += math.sqrt(dx * dx + dy * dy)
    return total


@_jit
def uniform_bases(rng, lower, upper, out):
    """``Uniform(W_m)`` for all four bases into ``out (4, 2)`` [m]."""
    for j in range(4):
        for k in range(2):
            out[j, k] = rng.uniform(lower[k], upper[k])


@_jit
def goal_circle_radii(goal, pos, tries, fails, lo, n, r_gc, radii):
    """Algorithm 2's goal-circle radius per base [m] into ``radii (4,)``: ``r_gc``, widened to
    reach base j at the vertex in ``[lo, n)`` with the highest failure rate for j."""
    for j in range(4):
        worst, best = lo, -1.0
        for v in range(lo, n):
            rate = fails[v, j] / max(1, tries[v, j])
            if rate > best:
                worst, best = v, rate
        dx, dy = goal[j, 0] - pos[worst, j, 0], goal[j, 1] - pos[worst, j, 1]
        reach = math.sqrt(dx * dx + dy * dy)
        radii[j] = max(r_gc, reach) if best > 0.0 else r_gc


@_jit
def adaptive_sample_alg2(rng, goal, lower, upper, r_gc, p, pos, goal_ext, tries, fails, lo, n,
                         out):
    """Algorithm 2 from the frontier vertex ``p`` into ``out (4, 2)`` [m]
    (:class:`planners.samplers.AdaptiveSampler`)."""
    radii = np.empty(4)
    have_radii = False
    for j in range(4):
        if not goal_ext[p, j]:
            out[j, 0], out[j, 1] = goal[j, 0], goal[j, 1]
            continue
        if rng.uniform() < fails[p, j] / max(1, tries[p, j]):
            out[j, 0] = rng.uniform(lower[0], upper[0])
            out[j, 1] = rng.uniform(lower[1], upper[1])
        else:
            if not have_radii:
                goal_circle_radii(goal, pos, tries, fails, lo, n, r_gc, radii)
                have_radii = True
            r = radii[j] * math.sqrt(rng.uniform())
            a = rng.uniform(0.0, 2.0 * np.pi)
            out[j, 0] = goal[j, 0] + r * math.cos(a)
            out[j, 1] = goal[j, 1] + r * math.sin(a)
    for j in range(4):
        for k in range(2):
            out[j, k] = min(max(out[j, k], lower[k]), upper[k])


@_jit
def steer_alg3(M0, M_rand, arrived, goal, eta, M1, arrived_new):
    """Algorithm 3: every base not yet arrived moves by at most ``η`` [m] towards its sample;
    one within ``SNAP·η`` of its goal snaps onto it. Writes ``M1 (4, 2)``, ``arrived_new (4,)``."""
    for j in range(4):
        dx, dy = M_rand[j, 0] - M0[j, 0], M_rand[j, 1] - M0[j, 1]
        n = math.sqrt(dx * dx + dy * dy)
        if n > eta:
            s = eta / n
            dx, dy = dx * s, dy * s
        if arrived[j]:
            M1[j, 0], M1[j, 1] = M0[j, 0], M0[j, 1]
        else:
            M1[j, 0], M1[j, 1] = M0[j, 0] + dx, M0[j, 1] + dy
        gx, gy = M1[j, 0] - goal[j, 0], M1[j, 1] - goal[j, 1]
        snap = math.sqrt(gx * gx + gy * gy) <= SNAP * eta
        if snap:
            M1[j, 0], M1[j, 1] = goal[j, 0], goal[j, 1]
        arrived_new[j] = arrived[j] or snap


@_jit
def all_close(a, b):
    """``numpy.allclose(a, b)`` for ``(4, 2)`` arrays (rtol 1e-5, atol 1e-8)."""
    for j in range(4):
        for k in range(2):
            if abs(a[j, k] - b[j, k]) > 1e-8 + 1e-5 * abs(b[j, k]):
                return False
    return True


@_jit
def edge_violations(M0, d_prev, M1, lower, upper, obs_xy, clear, L_m, cos_beta):
    """Per-base flags ``(4,)`` of the move ``M0 → M1`` (eq. 2–4, arena) from a vertex whose last
    directions of travel are ``d_prev (4, 2)``."""
    M1b = M1.reshape((1, 4, 2))
    bad = move_violations_eq2_3(M0, M1b, lower, upper, obs_xy, clear, L_m)[0]
    turn = turn_violations_eq4(d_prev, M0, M1b, cos_beta)[0]
    for j in range(4):
        bad[j] = bad[j] or turn[j]
    return bad


@_jit
def partial_step(M0, arrived0, bad, M1, arrived_new):
    """The step ``M0 → M1`` with the bases flagged in ``bad (4,)`` kept at ``M0`` and their
    arrival flags at ``arrived0`` (``PlannerConfig.partial_steps``), in place."""
    for j in range(4):
        if bad[j]:
            M1[j, 0], M1[j, 1] = M0[j, 0], M0[j, 1]
            arrived_new[j] = arrived0[j]


@_jit
def choose_parent(pos, direction, cost, arrived, lo, n, near, M1, arrived_new, eta, r_c,
                  lower, upper, obs_xy, clear, L_m, cos_beta, st):
    """RRT*-style cheapest valid parent within ``r_c`` [m] (Algorithm 1, lines 12–20;
    :meth:`planners.rrt.BaseRRT._choose_parent`). Counts its edge tests in ``st[CHECKS]``."""
    m = n - lo
    ok = np.zeros(m, dtype=np.bool_)
    total = np.empty(m)
    count = 0
    for i in range(m):
        v = lo + i
        good = True
        s = 0.0
        for j in range(4):
            if arrived[v, j] and not arrived_new[j]:
                good = False
            dx, dy = pos[v, j, 0] - M1[j, 0], pos[v, j, 1] - M1[j, 1]
            step = math.sqrt(dx * dx + dy * dy)
            if not step <= eta * (1 + 1e-9):
                good = False
            s += step
        if good and s <= r_c:
            ok[i] = True
            total[i] = cost[v] + s
            count += 1
    if count <= 1:
        return near
    cand = np.empty(count, dtype=np.int64)
    tot = np.empty(count)
    c = 0
    for i in range(m):
        if ok[i]:
            cand[c], tot[c] = lo + i, total[i]
            c += 1
    order = np.argsort(tot, kind="mergesort")
    best_cost = cost[near] + edge_cost_eq15(pos[near], M1)
    for r in range(count):
        k = cand[order[r]]
        if tot[order[r]] >= best_cost - 1e-12:
            break
        st[CHECKS] += 1
        bad = edge_violations(pos[k], direction[k], M1, lower, upper, obs_xy, clear, L_m,
                              cos_beta)
        if not bad.any():
            return k
    return near


@_jit
def draw_sample(rng, kind, p_goal, pool, lam, goal, lower, upper, r_gc, frontier, pos, goal_ext,
                tries, fails, lo, n, out):
    """``M_rand`` into ``out (4, 2)`` [m] from the sampler of ``kind`` (see :func:`grow`)."""
    if kind == ADAPTIVE and lam > 0.0 and pool.shape[0] > 0 and goal_ext[frontier].all() \
            and rng.uniform() < lam:
        pick = pool[rng.integers(0, pool.shape[0])]
        if edge_cost_eq15(pick, goal) < edge_cost_eq15(pos[frontier], goal):
            for j in range(4):
                for k in range(2):
                    out[j, k] = min(max(pick[j, k], lower[k]), upper[k])
            return
    if kind == ADAPTIVE:
        adaptive_sample_alg2(rng, goal, lower, upper, r_gc, frontier, pos, goal_ext, tries,
                             fails, lo, n, out)
    elif kind == GOAL_BIAS and rng.uniform() < p_goal:
        out[:, :] = goal
    else:
        uniform_bases(rng, lower, upper, out)


@_jit
def nearest(pos, lo, n, M_rand):
    """The vertex in ``[lo, n)`` of least eq. 15 cost to ``M_rand`` (the first on ties)."""
    near, best = lo, np.inf
    for v in range(lo, n):
        c = edge_cost_eq15(pos[v], M_rand)
        if c < best:
            near, best = v, c
    return near


@_jit
def grow(rng, kind, p_goal, pool, lam, tree, st, max_it, restart, chunk, partial, goal, lower,
         upper, r_gc, eta, r_c, obs_xy, clear, L_m, cos_beta, ee_goal, slack, ee_args):
    """Run RRT iterations (Algorithm 1) and append the vertices they add to ``tree``, until all
    four bases arrive (``ARRIVED``: ``st[FRONTIER]`` is the last vertex), ``chunk`` iterations
    pass (``CHUNK_DONE``), the tree's arrays are full (``FULL``: grow them and call again), or
    ``st[IT]`` reaches ``max_it`` or, with ``restart > 0``, ``st[GROWN] + restart``
    (``ITERATIONS_DONE``).

    ``tree``: the arrays of :class:`planners.rrt.Tree` (``pos, direction, heading, parent, cost,
    arrived, goal_extended, tries, fails, ee``), updated in place. ``st`` holds the iteration
    count, the frontier, the first vertex in Nearest's range, the vertex count, the edge tests
    made (each is two collision checks), the end-effector checks of the witnesses and the
    iteration that added the latest vertex. ``kind`` selects the sampler (``UNIFORM``,
    ``GOAL_BIAS`` with probability ``p_goal``, ``ADAPTIVE``; with ``lam > 0`` and a non-empty
    ``pool (P, 4, 2)`` [m], the adaptive sampler mixed with draws from the pool,
    :class:`planners.samplers.MixtureSampler`). With ``partial``
    (``PlannerConfig.partial_steps``) a step the move check flags is retried once with the
    flagged bases kept at ``near`` (:func:`partial_step`; the fail counts are those of the full
    step). The witnesses: :func:`witness_alg1` (``ee_goal (0 or 1, 3)``, ``slack (3,)``,
    ``ee_args``).
    """
    pos, direction, _, _, cost, arrived, goal_ext, tries, fails, _ = tree  # the rest: appended
    M_rand, M1 = np.empty((4, 2)), np.empty((4, 2))
    arrived_new = np.empty(4, dtype=np.bool_)
    work = (np.empty((4, 3)), np.empty(3),
            (np.empty((8, 3)), np.empty((4, 3)), np.empty((4, 3, 2, 3))), ee_scratch())
    done = 0
    while st[IT] < (max_it if restart == 0 else min(max_it, st[GROWN] + restart)):
        if done == chunk:
            return CHUNK_DONE
        if st[N] == pos.shape[0]:
            return FULL
        done += 1
        st[IT] += 1
        frontier, lo, n = st[FRONTIER], st[LO], st[N]
        draw_sample(rng, kind, p_goal, pool, lam, goal, lower, upper, r_gc, frontier, pos,
                    goal_ext, tries, fails, lo, n, M_rand)
        for j in range(4):
            if M_rand[j, 0] == goal[j, 0] and M_rand[j, 1] == goal[j, 1]:
                goal_ext[frontier, j] = True
        near = nearest(pos, lo, n, M_rand)
        st[FRONTIER] = near
        steer_alg3(pos[near], M_rand, arrived[near], goal, eta, M1, arrived_new)
        for j in range(4):
            if not arrived[near, j]:
                tries[near, j] += 1
        if all_close(M1, pos[near]):
            continue
        if not step_passes(pos, direction, arrived, fails, near, M1, arrived_new, partial,
                           lower, upper, obs_xy, clear, L_m, cos_beta, st):
            continue
        parent = choose_parent(pos, direction, cost, arrived, lo, n, near, M1, arrived_new, eta,
                               r_c, lower, upper, obs_xy, clear, L_m, cos_beta, st)
        if not add_vertex_alg1(tree, st, near, parent, M1, arrived_new, ee_goal, slack,
                               ee_args, work):
            continue
        if arrived_new.all():
            return ARRIVED
    return ITERATIONS_DONE


@_jit
def walk_route(tree, st, ws, route, max_it, chunk, goal, eta, lower, upper, obs_xy, clear, L_m,
               cos_beta, ee_goal, slack, ee_args):
    """:meth:`planners.rrt.BaseRRT.walk` compiled: follow ``route (R, 4, 2)`` [m] from the vertex
    ``ws[TIP]``, towards route point ``ws[NEXT]``, with Algorithm 3's steps, each move- and
    turn-checked (:func:`step_passes`) and witnessed (:func:`add_vertex_alg1`) and appended as
    a chain; a failed step skips to the next route point, and ``ROUTE_FAILS`` failures in a row
    end the walk. Returns ``ARRIVED`` (all four bases: ``ws[TIP]`` is the last vertex),
    ``ITERATIONS_DONE`` (the walk ended: its route, its failures or ``st[IT] = max_it``),
    ``CHUNK_DONE`` after ``chunk`` steps or ``FULL`` when the tree's arrays are full (call
    again: ``ws`` holds where it stopped). Each step counts as an iteration in ``st[IT]``."""
    pos, direction, _, _, _, arrived, _, tries, fails, _ = tree
    M1 = np.empty((4, 2))
    arrived_new = np.empty(4, dtype=np.bool_)
    work = (np.empty((4, 3)), np.empty(3),
            (np.empty((8, 3)), np.empty((4, 3)), np.empty((4, 3, 2, 3))), ee_scratch())
    done = 0
    while ws[NEXT] < route.shape[0] and ws[FAILED] < ROUTE_FAILS and st[IT] < max_it:
        if done == chunk:
            return CHUNK_DONE
        if st[N] == pos.shape[0]:
            return FULL
        tip = ws[TIP]
        steer_alg3(pos[tip], route[ws[NEXT]], arrived[tip], goal, eta, M1, arrived_new)
        if all_close(M1, pos[tip]):  # at this route point: on to the next
            ws[NEXT] += 1
            continue
        done += 1
        st[IT] += 1
        for j in range(4):
            if not arrived[tip, j]:
                tries[tip, j] += 1
        if not (step_passes(pos, direction, arrived, fails, tip, M1, arrived_new, False, lower,
                            upper, obs_xy, clear, L_m, cos_beta, st)
                and add_vertex_alg1(tree, st, tip, tip, M1, arrived_new, ee_goal, slack,
                                    ee_args, work)):
            ws[FAILED] += 1
            ws[NEXT] += 1
            continue
        ws[TIP], ws[FAILED] = st[N] - 1, 0
        if arrived_new.all():
            return ARRIVED
    return ITERATIONS_DONE


@_jit
def step_passes(pos, direction, arrived, fails, near, M1, arrived_new, partial, lower, upper,
                obs_xy, clear, L_m, cos_beta, st):
    """Whether the step ``near → M1 (4, 2)`` [m] passes the move and turn checks (eq. 2–4, the
    arena; :func:`edge_violations`, counted in ``st[CHECKS]``); the flagged bases that have not
    arrived count a failure at ``near``. With ``partial``, a flagged step is retried once with
    the flagged bases kept at ``near`` (:func:`partial_step`, which rewrites ``M1`` and
    ``arrived_new``)."""
    st[CHECKS] += 1
    bad = edge_violations(pos[near], direction[near], M1, lower, upper, obs_xy, clear, L_m,
                          cos_beta)
    if not bad.any():
        return True
    for j in range(4):
        if bad[j] and not arrived[near, j]:
            fails[near, j] += 1
    if not partial:
        return False
    partial_step(pos[near], arrived[near], bad, M1, arrived_new)
    if all_close(M1, pos[near]):
        return False
    st[CHECKS] += 1
    return not edge_violations(pos[near], direction[near], M1, lower, upper, obs_xy, clear, L_m,
                               cos_beta).any()


@_jit
def add_vertex_alg1(tree, st, near, parent, M1, arrived_new, ee_goal, slack, ee_args, work):
    """Algorithm 1, lines 9–11 and 21: the candidate ``M1 (4, 2)`` [m] (child of ``parent``,
    extended from ``near``) gets its headings and a witness (:func:`witness_alg1`) and is
    appended to ``tree`` (:meth:`planners.rrt.BaseRRT._add_candidate`); without a witness,
    ``near``'s moving bases count a failure. Whether it was appended. ``work``: scratch
    ``(b (4, 3), e (3,), levers, ee_scratch())``."""
    pos, direction, heading, parent_of, cost, arrived, _, _, fails, ee = tree
    b, e, levers, scratch = work
    b[:, :2] = M1
    _move_headings(pos[parent], M1, heading[parent], b[:, 2])
    found, checks = witness_alg1(b, ee[parent], arrived_new.all(), ee_goal, slack, levers,
                                 ee_args, scratch, e)
    st[EE_CHECKS] += checks
    if not found:
        for j in range(4):
            if not arrived[near, j]:
                fails[near, j] += 1
        return False
    k = st[N]
    _directions(pos[parent], M1, direction[parent], direction[k])
    for j in range(4):
        pos[k, j, 0], pos[k, j, 1] = M1[j, 0], M1[j, 1]
        heading[k, j] = b[j, 2]
        arrived[k, j] = arrived_new[j]
    parent_of[k], cost[k] = parent, cost[parent] + edge_cost_eq15(pos[parent], M1)
    ee[k] = e
    st[N], st[FRONTIER], st[GROWN] = k + 1, k, st[IT]
    for j in range(4):
        if arrived_new[j] and not arrived[parent, j]:
            st[LO] = k  # Nearest now searches the descendants of this vertex only
    return True


@_jit
def _feasible_at(b, P, c0b, K, ee_args, slack, scratch):
    """Whether the end-effector at ``P (3,)`` [m] keeps ``slack`` of eq. 5–7 at base poses ``b
    (4, 3)`` whose levers are ``c0b, K`` (:func:`mcdpr_gym.model.kernels.ee_feasible_eq5_7`)."""
    (heights, anchors, f, t_min, t_max, half, obstacles, L_c, l_min, l_max, tip_margin, no_load,
     column_radius, column_height) = ee_args
    return ee_feasible_eq5_7(b, P, c0b, K, heights, anchors, f, t_min, t_max, half, obstacles,
                             L_c, l_min, l_max, slack, tip_margin, no_load, 0, column_radius,
                             column_height, scratch)


@_jit
def witness_alg1(b, guess, final, ee_goal, slack, levers, ee_args, scratch, out):
    """Algorithm 1's end-effector witness for base poses ``b (4, 3)`` (lines 9–10;
    :meth:`planners.rrt.BaseRRT._witness`): the first feasible of the parent's witness ``guess``
    [m] and the points ``WITNESS_HEIGHTS`` above the formation's centre, else of a 3 × 3 grid over
    the formation at ``GRID_HEIGHTS``; for the ``final`` vertex ``ee_goal`` alone when it has
    rows, all with zero slack. Writes it into ``out (3,)``; returns whether one was found and the
    checks that testing the candidates in batches (as the Python method does) counts.
    ``levers``: the pose levers' scratch ``(a, c0b, K)`` (:func:`pose_levers_eq12_13`),
    ``ee_args``: the robot and scene (:func:`_feasible_at`), ``slack (3,)`` the checker's."""
    a, c0b, K = levers
    heights = ee_args[0]
    contacts, com, weight = ee_args[-3], ee_args[-2], ee_args[-1]
    pose_levers_eq12_13(b, heights, contacts, com, weight, a, c0b, K)
    args = ee_args[:-3]
    use = np.zeros(3) if final else slack
    if final and ee_goal.shape[0] > 0:
        out[:] = ee_goal[0]
        return _feasible_at(b, out, c0b, K, args, use, scratch), 1
    out[:] = guess
    if _feasible_at(b, out, c0b, K, args, use, scratch):
        return True, 1 + len(WITNESS_HEIGHTS)
    cx = (((b[0, 0] + b[1, 0]) + b[2, 0]) + b[3, 0]) / 4.0
    cy = (((b[0, 1] + b[1, 1]) + b[2, 1]) + b[3, 1]) / 4.0
    for z in WITNESS_HEIGHTS:
        out[0], out[1], out[2] = cx, cy, z
        if _feasible_at(b, out, c0b, K, args, use, scratch):
            return True, 1 + len(WITNESS_HEIGHTS)
    lo_x, hi_x = min(b[0, 0], b[1, 0], b[2, 0], b[3, 0]), max(b[0, 0], b[1, 0], b[2, 0], b[3, 0])
    lo_y, hi_y = min(b[0, 1], b[1, 1], b[2, 1], b[3, 1]), max(b[0, 1], b[1, 1], b[2, 1], b[3, 1])
    checks = 1 + len(WITNESS_HEIGHTS) + 9 * len(GRID_HEIGHTS)
    for z in GRID_HEIGHTS:
        for ix in range(1, 4):  # np.linspace(lo, hi, 5)[1:-1]: i · ((hi − lo) / 4) + lo
            for iy in range(1, 4):
                out[0] = ix * ((hi_x - lo_x) / 4.0) + lo_x
                out[1] = iy * ((hi_y - lo_y) / 4.0) + lo_y
                out[2] = z
                if _feasible_at(b, out, c0b, K, args, use, scratch):
                    return True, checks
    return False, checks


@_jit
def jump_shortcut(M0, d_prev, th_prev, ee_prev, M1, final, eta, lower, upper, obs_xy, clear,
                  L_m, cos_beta, ee_goal, slack, ee_args, counts):
    """The shortcut's jump ``M0 → M1 (4, 2)`` [m] (:func:`planners.shortcut._try_jump`): the
    states every base at most ``eta`` [m] apart, each checked for eq. 2–4 and the arena from the
    one before (the last direction of travel ``d_prev (4, 2)``), then each given a witness
    (:func:`witness_alg1`, from ``ee_prev`` on, the last one ``final``) at the headings of the
    jump (``th_prev (4,)`` [rad] for a base that stays). Returns the states ``(n, 4, 2)`` and
    witnesses ``(n, 3)`` (no rows when the jump fails), the jump's direction and headings; adds
    the move checks and the end-effector checks made to ``counts (2,)``."""
    n = 1
    for j in range(4):
        dx, dy = M1[j, 0] - M0[j, 0], M1[j, 1] - M0[j, 1]
        n = max(n, math.ceil(math.sqrt(dx * dx + dy * dy) / eta - 1e-9))
    states, wit = np.empty((n, 4, 2)), np.empty((n, 3))
    direction, heading = np.empty((4, 2)), np.empty(4)
    d_last = d_prev.copy()
    for k in range(n):  # the moves first: cheaper than the witnesses
        s = (k + 1) / n
        for j in range(4):
            for x in range(2):
                states[k, j, x] = M0[j, x] + s * (M1[j, x] - M0[j, x])
        prev = M0 if k == 0 else states[k - 1]
        counts[0] += 2
        if edge_violations(prev, d_last, states[k], lower, upper, obs_xy, clear, L_m,
                           cos_beta).any():
            return states[:0], wit[:0], direction, heading
        _directions(prev, states[k], d_last, d_last)
    _directions(M0, M1, d_prev, direction)
    _move_headings(M0, M1, th_prev, heading)
    b = np.empty((4, 3))
    b[:, 2] = heading
    levers = (np.empty((8, 3)), np.empty((4, 3)), np.empty((4, 3, 2, 3)))
    scratch, guess = ee_scratch(), ee_prev.copy()
    for k in range(n):
        b[:, :2] = states[k]
        found, checks = witness_alg1(b, guess, final and k == n - 1, ee_goal, slack, levers,
                                     ee_args, scratch, wit[k])
        counts[1] += checks
        if not found:
            return states[:0], wit[:0], direction, heading
        guess[:] = wit[k]
    return states, wit, direction, heading


@_jit
def _move_headings(M0, M1, prev, out):
    """Headings ``(4,)`` [rad] of the moves ``M0 → M1 (4, 2)`` into ``out``: the direction of
    travel (libm's ``atan2``), ``prev``'s for a base that moves no more than 1e-12 m
    (:func:`planners.rrt.vertex_headings`)."""
    for j in range(4):
        dx, dy = M1[j, 0] - M0[j, 0], M1[j, 1] - M0[j, 1]
        out[j] = math.atan2(dy, dx) if math.sqrt(dx * dx + dy * dy) > 1e-12 else prev[j]


@_jit
def _directions(M0, M1, keep, out):
    """Unit directions ``(4, 2)`` of the moves ``M0 → M1`` into ``out``, ``keep``'s for a base
    that moves no more than 1e-12 m (``out`` may be ``keep``)."""
    for j in range(4):
        dx, dy = M1[j, 0] - M0[j, 0], M1[j, 1] - M0[j, 1]
        norm = math.sqrt(dx * dx + dy * dy)
        if norm > 1e-12:
            out[j, 0], out[j, 1] = dx / norm, dy / norm
        else:
            out[j, 0], out[j, 1] = keep[j, 0], keep[j, 1]


@_jit
def segments_clear(pts, centres, clear):
    """Flags ``(N, N)``: the segment ``pts[i] → pts[k]`` [m] keeps more than ``clear[q]`` from
    every centre ``centres[q]`` (eq. 3 for a straight move of a base's centre; symmetric, and
    true on the diagonal unless the point itself is too close).
    :func:`planners.visibility.segments_clear_reference` is the NumPy reference."""
    n = pts.shape[0]
    out = np.ones((n, n), dtype=np.bool_)
    for i in range(n):
        for k in range(i, n):
            for q in range(centres.shape[0]):
                d = point_segment_distance_2d(centres[q, 0], centres[q, 1], pts[i, 0], pts[i, 1],
                                              pts[k, 0], pts[k, 1])
                if not d > clear[q]:
                    out[i, k] = out[k, i] = False
                    break
    return out


@_jit
def invalid_states(M, lower, upper, obs_xy, clear, L_m):
    """Flags ``(N,)``: configuration ``M[r] (4, 2)`` [m] breaks eq. 2, eq. 3 or the arena (the
    move check of a move that stays put)."""
    bad = np.zeros(M.shape[0], dtype=np.bool_)
    for r in range(M.shape[0]):
        bad[r] = move_violations_eq2_3(M[r], M[r: r + 1], lower, upper, obs_xy, clear, L_m).any()
    return bad


CHUNK = 256  # iterations per grow() call between looks at the clock


def sampler_kind(sampler: object) -> int | None:
    """The compiled loop's code for a built-in sampler (exactly these classes), else None."""
    kinds = {UniformSampler: UNIFORM, GoalBiasSampler: GOAL_BIAS, AdaptiveSampler: ADAPTIVE,
             MixtureSampler: ADAPTIVE}
    return kinds.get(type(sampler))


NO_POOL = np.zeros((0, 4, 2))


def sampler_pool(sampler: object) -> tuple[np.ndarray, float]:
    """The proposal pool ``(P, 4, 2)`` [m] and mixing weight of a :class:`MixtureSampler`
    (empty and 0 for the other samplers)."""
    if isinstance(sampler, MixtureSampler) and sampler.active:
        return sampler.pool, float(sampler.lam)
    return NO_POOL, 0.0


_warm = False


def warm_up() -> float:
    """Load :func:`grow` and :func:`jump_shortcut` from numba's on-disk cache (compiling them on
    a cold cache) with a tiny tree of the types :meth:`planners.rrt.BaseRRT.solve` and
    :func:`planners.shortcut.shortcut_path` pass; the seconds it took (0 when
    already done in this process). :mod:`planners.rrt` calls it once at import."""
    global _warm
    if _warm:
        return 0.0
    import time

    t0 = time.perf_counter()
    cap = 2
    st = np.zeros(STATE_SIZE, dtype=np.int64)
    st[N] = 1
    z2, v3 = np.zeros(2), np.zeros(3)
    tree = (np.zeros((cap, 4, 2)), np.zeros((cap, 4, 2)), np.zeros((cap, 4)),
            np.full(cap, -1), np.zeros(cap), np.zeros((cap, 4), dtype=bool),
            np.zeros((cap, 4), dtype=bool), np.zeros((cap, 4), dtype=np.int64),
            np.zeros((cap, 4), dtype=np.int64), np.zeros((cap, 3)))
    ee_args = (np.zeros(8), np.zeros((8, 3)), v3, 0.0, 1.0, v3, np.zeros((0, 4)), 0.0, 0.0, 1.0,
               0.0, np.zeros((0, 4, 3)), 0.0, 1.0, np.zeros((3, 2)), v3, 0.0)
    grow(np.random.default_rng(0), ADAPTIVE, 0.0, np.zeros((1, 4, 2)), 0.5, tree, st, 1, 0, 1,
         False, np.zeros((4, 2)), z2, np.ones(2), 0.1, 0.1, 0.1, np.zeros((0, 2)), np.zeros(0),
         0.0, 0.0, np.zeros((0, 3)), v3, ee_args)
    jump_shortcut(np.zeros((4, 2)), np.zeros((4, 2)), np.zeros(4), v3, np.ones((4, 2)), False,
                  0.5, z2, np.ones(2), np.zeros((0, 2)), np.zeros(0), 0.0, 0.0,
                  np.zeros((0, 3)), v3, ee_args, np.zeros(2, dtype=np.int64))
    _warm = True
    return time.perf_counter() - t0
