"""Benchmark of the batched model on this machine (not a test: the numbers are for the notes).

Reports, for one base configuration of a paper scenario:

* end-effector cells per second for γ_k + γ_s (``performance``), against a plain per-cell
  Python loop over the same code;
* cells per second with the eq. 5–6 margins against the scenario's 10 obstacles added (exact,
  and with the feasibility cutoff the planner uses);
* time per call of the eq. 7 LP (HiGHS) and of the batched closed-form tension distribution;
* every compiled kernel of :mod:`mcdpr_gym.model.kernels` against the NumPy function it mirrors:
  time per call on one state, and time per state on ``--states`` states (the batch drivers);
* the kernels' cold compile time (a fresh, empty ``NUMBA_CACHE_DIR``) and the warm import times
  of ``mcdpr_gym`` and of ``planners.validity`` (which loads the kernels), each in a new process.

Medians of ``--repeats`` runs, single process. Usage: ``python scripts/bench_model.py``
(``--skip-compile`` leaves out the cold compile, which takes tens of seconds).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable

import numpy as np

from mcdpr_gym.cli import int_at_least, script_parser
from mcdpr_gym.config import get_preset
from mcdpr_gym.model.constraints import cable_length_margin, cable_obstacle_margin
from mcdpr_gym.model.indices import CHUNK, cable_state, performance
from mcdpr_gym.model.statics import closed_form_tensions, wrench_feasibility
from mcdpr_gym.scenario import scenario_from_seed


def _median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _grid(bases: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    lo = bases[:, :2].min(axis=0)
    hi = bases[:, :2].max(axis=0)
    return np.column_stack([rng.uniform(lo[0], hi[0], n), rng.uniform(lo[1], hi[1], n),
                            rng.uniform(0.3, 1.5, n)])


def _margins(bases, P, robot, limits, obstacles, cutoff):
    out = []
    for k in range(0, len(P), CHUNK):
        cs = cable_state(bases, P[k: k + CHUNK], robot)
        out.append(cable_obstacle_margin(cs, P[k: k + CHUNK], robot, obstacles, limits.L_c,
                                         cutoff=cutoff).min(axis=(-1, -2)))
        out.append(cable_length_margin(cs.length, limits.l_min, limits.l_max).min(axis=-1))
    return out


def main() -> None:
    ap = script_parser(__doc__)
    count = int_at_least(1)
    ap.add_argument("--cells", type=count, default=100_000, help="grid cells per evaluation")
    ap.add_argument("--repeats", type=count, default=7, help="repetitions (median reported)")
    ap.add_argument("--lp-calls", type=count, default=300, help="LP calls to time")
    ap.add_argument("--states", type=count, default=4096, help="states per batch (kernels)")
    ap.add_argument("--skip-compile", action="store_true", help="no cold compile timing")
    ap.add_argument("--rrt-seeds", type=count, default=4, help="searches in the RRT-loop timing")
    args = ap.parse_args()
    preset = get_preset("paper")
    robot, limits = preset.robot, preset.constraints
    scn = scenario_from_seed(0)
    bases = scn.bases_start
    rng = np.random.default_rng(0)
    P = _grid(bases, args.cells, rng)
    performance(bases, P[:1000], robot)  # warm-up

    t_vec = _median_time(lambda: performance(bases, P, robot), args.repeats)
    n_loop = 500
    t_loop = _median_time(lambda: [performance(bases, p, robot) for p in P[:n_loop]], 3)
    print(f"cells: {args.cells}, repeats: {args.repeats} (median), one base configuration")
    print(f"γ_k + γ_s batched           : {args.cells / t_vec:12,.0f} cells/s "
          f"({t_vec * 1e3:.1f} ms per grid)")
    print(f"γ_k + γ_s per-cell loop     : {n_loop / t_loop:12,.0f} cells/s "
          f"(speed-up {t_loop / n_loop / (t_vec / args.cells):.0f}×)")
    obstacles = scn.obstacles
    for cutoff, label in ((np.inf, "exact"), (0.0, "cutoff L_c")):
        t = _median_time(lambda c=cutoff: (performance(bases, P, robot),
                                           _margins(bases, P, robot, limits, obstacles, c)),
                         args.repeats)
        print(f"γ + eq. 5–6 margins ({label:<10}): {args.cells / t:12,.0f} cells/s "
              f"vs {len(obstacles)} obstacles")
    states = P[: args.lp_calls]
    cs = cable_state(bases, states, robot)
    lp_times = []
    for k in range(len(states)):
        t0 = time.perf_counter()
        wrench_feasibility(cs.u[k], cs.c0[k], cs.C[k], robot)
        lp_times.append(time.perf_counter() - t0)
    print(f"eq. 7 LP (HiGHS)            : {np.median(lp_times) * 1e3:8.3f} ms per call (median of "
          f"{len(states)}; p90 {np.percentile(lp_times, 90) * 1e3:.3f} ms)")
    cs_all = cable_state(bases, P, robot)
    t_cf = _median_time(lambda: closed_form_tensions(cs_all.u, robot), args.repeats)
    print(f"closed-form tensions batched: {t_cf / args.cells * 1e6:8.3f} µs per state")
    bench_kernels(args.states, args.repeats)
    bench_rrt(range(args.rrt_seeds), 20_000)
    bench_startup(args.skip_compile)


def _per_call(fn: Callable[[], object], min_time: float = 0.2) -> float:
    """Median time [s] of one call of ``fn`` (batches of calls lasting about ``min_time``)."""
    fn()
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        if time.perf_counter() - t0 > min_time / 5 or n > 10**6:
            break
        n *= 4
    return _median_time(lambda: [fn() for _ in range(n)], 5) / n


def _row(name: str, t_ref: float, t_ker: float, unit: str = "µs per call") -> None:
    print(f"  {name:<40} NumPy {t_ref * 1e6:10.2f}  kernel {t_ker * 1e6:9.3f}  "
          f"({t_ref / t_ker:6.1f}×) {unit}")


def bench_kernels(n_states: int, repeats: int) -> None:
    """Every kernel against its NumPy reference: one state per call, then per state in a batch."""
    from mcdpr_gym.model import kernels as K
    from mcdpr_gym.model.collision import box_cylinder_distance, segment_cylinder_distance
    from mcdpr_gym.model.kinematics import gamma_k, jacobian
    from mcdpr_gym.model.statics import wrench_capacity_margin
    from mcdpr_gym.model.tipping import gamma_s, tipping_coefficients
    from planners import ee_search
    from planners.validity import Checker

    K.warm_up(margins=True)  # every driver timed below loaded (or compiled) before timing
    preset = get_preset("paper")
    robot = preset.robot
    scn = scenario_from_seed(0)
    fast = Checker(scn, preset, use_kernels=True)
    ref = Checker(scn, preset, use_kernels=False)
    bases = np.asarray(scn.bases_start, dtype=float)
    rng = np.random.default_rng(1)
    P = _grid(bases, n_states, rng)
    p = np.array([[*bases[:, :2].mean(axis=0), 0.8]])
    cs1 = cable_state(bases, p, robot)
    u1, c01, C1 = cs1.u[0], cs1.c0[0], cs1.C[0]
    com, f = np.asarray(robot.com_offset, dtype=float), -np.asarray(robot.ee_weight, dtype=float)
    a, l_, u, length = np.empty((8, 3)), np.empty((8, 3)), np.empty((8, 3)), np.empty(8)
    c0, C = np.empty((4, 3)), np.empty((4, 3, 2))
    seg0, seg1 = np.array([4.0, 3.0, 0.3]), np.array([5.0, 4.0, 0.8])
    cyl, half = np.array([4.5, 3.6, 0.2, 1.0]), np.full(3, 0.05)
    print(f"\nkernels (numba {__import__('numba').__version__}) vs NumPy, one state per call:")
    rows = [
        ("cable state (eq. 1)", lambda: cable_state(bases, p, robot),
         lambda: K.cable_state_eq1(bases, p[0], robot.heights, robot.anchors, a, l_, length, u)),
        ("tipping coefficients (eq. 12–13)",
         lambda: tipping_coefficients(bases, cs1.a, cs1.u, robot),
         lambda: K.tipping_coefficients_eq12_13(bases, a, u, robot.contacts, com,
                                                robot.base_weight, c0, C)),
        ("γ_k (eq. 8–11)", lambda: gamma_k(jacobian(cs1.u)), lambda: K.gamma_k_eq10_11(u1)),
        ("γ_s (eq. 14)", lambda: gamma_s(cs1.c0, cs1.C, robot.t_min, robot.t_max),
         lambda: K.gamma_s_eq14(c01, C1, robot.t_min, robot.t_max)),
        ("segment–cylinder distance (eq. 5)", lambda: segment_cylinder_distance(seg0, seg1, cyl),
         lambda: K.segment_cylinder_distance_eq5(seg0, seg1, cyl, 1e-10, np.inf)),
        ("box–cylinder distance (eq. 5)", lambda: box_cylinder_distance(seg1, 0.05, cyl),
         lambda: K.box_cylinder_distance_eq5(seg1, half, cyl)),
        ("cable-length margin (eq. 6)",
         lambda: cable_length_margin(cs1.length, 0.5, 4.0).min(axis=-1),
         lambda: K.cable_length_margin_eq6(cs1.length[0], 0.5, 4.0)),
        ("capacity margin (eq. 7)", lambda: wrench_capacity_margin(cs1.u, cs1.c0, cs1.C, robot),
         lambda: K.capacity_margin_eq7(u1, c01, C1, robot.t_min, robot.t_max, f)),
        ("Checker.ee_margins, 1 position", lambda: ref.ee_margins(bases, p),
         lambda: fast.ee_margins(bases, p)),
        ("Checker.ee_margins, 6 positions (witness)", lambda: ref.ee_margins(bases, P[:6]),
         lambda: fast.ee_margins(bases, P[:6])),
        ("Checker.ee_feasible, 6 positions (witness)",
         lambda: ref.ee_feasible(bases, P[:6]), lambda: fast.ee_feasible(bases, P[:6])),
        ("Checker.move_violations, 1 move", lambda: ref.move_violations(bases[:, :2], P[:4, :2]),
         lambda: fast.move_violations(bases[:, :2], P[:4, :2])),
        ("Checker.turn_violations, 1 move",
         lambda: ref.turn_violations(P[4:8, :2] - 5.0, bases[:, :2], P[:4, :2]),
         lambda: fast.turn_violations(P[4:8, :2] - 5.0, bases[:, :2], P[:4, :2])),
        *_rrt_rows(scn, preset, bases, p[0]),
    ]
    for name, f_ref, f_ker in rows:
        _row(name, _per_call(f_ref), _per_call(f_ker))
    print(f"per state, {n_states} states per call:")
    B = np.broadcast_to(bases, (n_states, 4, 3)).copy()
    moves = bases[None, :, :2] + rng.normal(0.0, 0.2, (n_states, 4, 2))
    args = (robot.heights, robot.anchors, robot.contacts, com, robot.base_weight,
            robot.t_min, robot.t_max)
    K.performance_batch(B[:1], P[:1], *args)  # loaded before timing (benchmarks only use it)
    batches = [
        ("γ_k + γ_s (performance, eq. 1, 8–14)", lambda: performance(B, P, robot),
         lambda: K.performance_batch(B, P, *args)),
        ("Checker.ee_margins (eq. 1, 5–7)", lambda: ref.ee_margins(bases, P),
         lambda: fast.ee_margins(bases, P)),
        ("Checker.ee_feasible (eq. 5–7 verdict, early exits)",
         lambda: ref.ee_feasible(bases, P), lambda: fast.ee_feasible(bases, P)),
        ("  the same, kernel margins > 0 (no early exits)", lambda: fast.ee_margins(bases, P) > 0,
         lambda: fast.ee_feasible(bases, P)),
        ("Checker.move_violations (eq. 2–3)", lambda: ref.move_violations(bases[:, :2], moves),
         lambda: fast.move_violations(bases[:, :2], moves)),
        ("Checker.ee_geometry_holds (columns, eq. 5–6)",
         lambda: ref.ee_geometry_holds(bases, P), lambda: fast.ee_geometry_holds(bases, P)),
        ("end-effector search's γ (cheap tests first)",
         lambda: ee_search._gammas(ref, bases[None], [P], ref.slack),
         lambda: ee_search._gammas(fast, bases[None], [P], fast.slack)),
        ("Algorithm 4, the 6 best feasible (lazy, γ order)",
         lambda: ee_search.best_feasible_many(ref, bases[None], [P], k=6),
         lambda: ee_search.best_feasible_many(fast, bases[None], [P], k=6)),
    ]
    for name, f_ref, f_ker in batches:
        t_ref = _median_time(f_ref, repeats) / n_states
        t_ker = _median_time(f_ker, repeats) / n_states
        _row(name, t_ref, t_ker, "µs per state")


def _rrt_rows(scn, preset, bases: np.ndarray, guess: np.ndarray) -> list[tuple]:
    """The RRT's compiled witness (``rrt_kernels.witness_alg1``, the candidates of one vertex)
    and the shortcut's jump (``rrt_kernels.jump_shortcut``, 1.2 m for every base) against the
    Python methods, as ``bench_kernels`` rows."""
    from planners import rrt_kernels as R
    from planners import shortcut
    from planners.rrt import BaseRRT
    from planners.samplers import AdaptiveSampler
    from planners.validity import Checker

    rrts = [BaseRRT(Checker(scn, preset, use_kernels=k), preset, AdaptiveSampler())
            for k in (False, True)]
    ee_goal, slack, ee_args = rrts[1].witness_args()
    work = ((np.empty((8, 3)), np.empty((4, 3)), np.empty((4, 3, 2, 3))),
            R.ee_scratch(), np.empty(3))
    B, g = np.ascontiguousarray(bases), np.ascontiguousarray(guess)
    M0 = np.ascontiguousarray(bases[:, :2])
    M1 = M0 + np.array([1.0, 0.66]) * np.sign(5.0 - M0)  # towards the arena's middle
    d0, th0 = np.zeros((4, 2)), np.ascontiguousarray(bases[:, 2])
    shared = shortcut.jump_args(rrts[1])
    return [
        ("RRT witness, 1 vertex (Algorithm 1)", lambda: rrts[0]._witness(B, g, False),
         lambda: R.witness_alg1(B, g, False, ee_goal, slack, work[0], ee_args, work[1],
                                work[2])),
        ("shortcut jump, 1.2 m per base",
         lambda: shortcut._try_jump(rrts[0], M0, d0, th0, g, M1, False),
         lambda: shortcut._try_jump(rrts[1], M0, d0, th0, g, M1, False, shared)),
    ]


def bench_rrt(seeds: range, max_iterations: int) -> None:
    """The RRT's inner loop: compiled (planners.rrt_kernels) against the Python loop, the same
    searches (byte-identical trees), per iteration and per search."""
    from mcdpr_gym.config import get_preset
    from planners.rrt import BaseRRT
    from planners.samplers import AdaptiveSampler
    from planners.validity import Checker

    preset = get_preset("paper")
    totals = {True: [0.0, 0], False: [0.0, 0]}
    for seed in seeds:
        scn = scenario_from_seed(seed)
        for compiled in (True, False):
            chk = Checker(scn, preset, use_kernels=compiled)
            rrt = BaseRRT(chk, preset, AdaptiveSampler(), max_iterations=max_iterations)
            t0 = time.process_time()
            res = rrt.solve(np.random.default_rng(seed), 600.0)
            totals[compiled][0] += time.process_time() - t0
            totals[compiled][1] += res.iterations
    (tc, nc), (tp, npy) = totals[True], totals[False]
    print(f"\nRRT base search (adaptive, paper seeds {seeds.start}-{seeds.stop - 1}, witnesses "
          f"included): Python loop {tp / npy * 1e6:.1f} µs per iteration, compiled "
          f"{tc / nc * 1e6:.1f} µs ({tp / tc:.1f}×); {npy} iterations, "
          f"{tp:.2f} s vs {tc:.2f} s CPU")


def _python(code: str, env: dict[str, str] | None = None) -> str:
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True, env={**os.environ, **(env or {})}).stdout.strip()


def bench_startup(skip_compile: bool) -> None:
    """Cold compile time (empty cache) and warm import times, each in a fresh interpreter."""
    timed = ("import time; t = time.perf_counter(); import {mod}; "
             "print(f'{{time.perf_counter() - t:.3f}}')")
    print("\nstart-up (fresh interpreter each):")
    if not skip_compile:
        for margins, what in ((False, "what the planner loads at import"),
                              (True, "and the margins driver (iterative baseline)")):
            with tempfile.TemporaryDirectory() as cache:
                code = ("import time; from mcdpr_gym.model import kernels as K; "
                        f"t = time.perf_counter(); K.warm_up(margins={margins}); "
                        "import planners.rrt_kernels as R; R.warm_up(); "
                        "print(f'{time.perf_counter() - t:.2f}')")
                cold = _python(code, {"NUMBA_CACHE_DIR": cache})
                warm = _python(code, {"NUMBA_CACHE_DIR": cache})
            print(f"  model kernels + RRT loop, {what}: cold compile (empty NUMBA_CACHE_DIR) "
                  f"{cold} s; load from that cache: {warm} s")
    for mod in ("mcdpr_gym", "mcdpr_gym.model.kernels", "planners.validity", "planners.rrt"):
        times = sorted(float(_python(timed.format(mod=mod))) for _ in range(3))
        print(f"  warm import {mod:<26}: {times[1]:.3f} s (median of 3)")


if __name__ == "__main__":
    main()
