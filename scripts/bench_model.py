"""Benchmark of the batched model on this machine (not a test: the numbers are for the notes).

Reports, for one base configuration of a paper scenario:

* end-effector cells per second for γ_k + γ_s (``performance``), against a plain per-cell
  Python loop over the same code;
* cells per second with the eq. 5–6 margins against the scenario's 10 obstacles added (exact,
  and with the feasibility cutoff the planner uses);
* time per call of the eq. 7 LP (HiGHS) and of the batched closed-form tension distribution.

Medians of ``--repeats`` runs, single process. Usage: ``python scripts/bench_model.py``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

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
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=100_000, help="grid cells per evaluation")
    ap.add_argument("--repeats", type=int, default=7, help="repetitions (median reported)")
    ap.add_argument("--lp-calls", type=int, default=300, help="LP calls to time")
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


if __name__ == "__main__":
    main()
