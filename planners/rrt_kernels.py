"""The RRT's inner loop compiled: sample, nearest, steer, move and turn checks, choose parent.

:meth:`planners.rrt.BaseRRT.solve` runs these when the sampler is one of the built-in ones
(uniform, goal-bias, adaptive) and the kernels are enabled (``MCDPR_KERNELS`` unset); the Python
loop of that module stays the reference and gives the same plans, byte for byte (the random
draws come from the same ``numpy.random.Generator``, whose state numba shares).

:func:`grow` runs iterations until one yields a candidate vertex, which then needs an
end-effector witness (eq. 5–7, found in Python by the checker, which counts it), or until a
chunk of iterations ends (so that the caller can look at the clock) or the iteration cap is
reached. Units: metres; the arithmetic mirrors :mod:`planners.rrt` and :mod:`planners.samplers`
operation for operation, so that both paths round alike.
"""

from __future__ import annotations

import math

import numpy as np

from mcdpr_gym.model.kernels import _jit, move_violations_eq2_3, turn_violations_eq4
from planners.samplers import AdaptiveSampler, GoalBiasSampler, MixtureSampler, UniformSampler

UNIFORM, GOAL_BIAS, ADAPTIVE = 0, 1, 2  # sampler kinds
# grow()'s outcomes
CHUNK_DONE, CANDIDATE, ITERATIONS_DONE = 0, 1, 2
# slots of grow()'s integer state vector
IT, FRONTIER, LO, N, CHECKS, NEAR, PARENT = range(7)
STATE_SIZE = 7
SNAP = 0.5  # as planners.rrt.SNAP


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
def grow(rng, kind, p_goal, pool, lam, pos, direction, cost, arrived, goal_ext, tries, fails,
         st, max_it, chunk, partial, goal, lower, upper, r_gc, eta, r_c, obs_xy, clear, L_m,
         cos_beta, M1, arrived_new):
    """Run RRT iterations (Algorithm 1 up to the witness) until one yields a candidate vertex
    (``CANDIDATE``: ``M1``, ``arrived_new``, ``st[NEAR]`` and ``st[PARENT]`` hold it), ``chunk``
    iterations pass (``CHUNK_DONE``) or ``st[IT]`` reaches ``max_it`` (``ITERATIONS_DONE``).

    ``st`` holds the iteration count, the frontier, the first vertex in Nearest's range, the
    vertex count and the edge tests made (each is two collision checks); the tree's arrays are
    updated in place (``goal_ext``, ``tries``, ``fails``). ``kind`` selects the sampler
    (``UNIFORM``, ``GOAL_BIAS`` with probability ``p_goal``, ``ADAPTIVE``; with ``lam > 0``
    and a non-empty ``pool (P, 4, 2)`` [m], the adaptive sampler mixed with draws from the pool,
    :class:`planners.samplers.MixtureSampler`). With ``partial`` (``PlannerConfig.partial_steps``)
    a step the move check flags is retried once with the flagged bases kept at ``near``
    (:func:`partial_step`; the fail counts are those of the full step).
    """
    M_rand = np.empty((4, 2))
    done = 0
    while st[IT] < max_it:
        if done == chunk:
            return CHUNK_DONE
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
        st[CHECKS] += 1
        bad = edge_violations(pos[near], direction[near], M1, lower, upper, obs_xy, clear, L_m,
                              cos_beta)
        if bad.any():
            for j in range(4):
                if bad[j] and not arrived[near, j]:
                    fails[near, j] += 1
            if not partial:
                continue
            partial_step(pos[near], arrived[near], bad, M1, arrived_new)
            if all_close(M1, pos[near]):
                continue
            st[CHECKS] += 1
            if edge_violations(pos[near], direction[near], M1, lower, upper, obs_xy, clear, L_m,
                               cos_beta).any():
                continue
        st[NEAR] = near
        st[PARENT] = choose_parent(pos, direction, cost, arrived, lo, n, near, M1, arrived_new,
                                   eta, r_c, lower, upper, obs_xy, clear, L_m, cos_beta, st)
        return CANDIDATE
    return ITERATIONS_DONE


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
    """Load :func:`grow` from numba's on-disk cache (compiling it on a cold cache) with a tiny
    tree of the types :meth:`planners.rrt.BaseRRT.solve` passes; the seconds it took (0 when
    already done in this process). :mod:`planners.rrt` calls it once at import."""
    global _warm
    if _warm:
        return 0.0
    import time

    t0 = time.perf_counter()
    cap = 2
    st = np.zeros(STATE_SIZE, dtype=np.int64)
    st[N] = 1
    z2 = np.zeros(2)
    grow(np.random.default_rng(0), ADAPTIVE, 0.0, np.zeros((1, 4, 2)), 0.5,
         np.zeros((cap, 4, 2)), np.zeros((cap, 4, 2)), np.zeros(cap),
         np.zeros((cap, 4), dtype=bool), np.zeros((cap, 4), dtype=bool),
         np.zeros((cap, 4), dtype=np.int64), np.zeros((cap, 4), dtype=np.int64), st, 1, 1, False,
         np.zeros((4, 2)), z2, np.ones(2), 0.1, 0.1, 0.1, np.zeros((0, 2)), np.zeros(0), 0.0,
         0.0, np.empty((4, 2)), np.empty(4, dtype=bool))
    _warm = True
    return time.perf_counter() - t0
