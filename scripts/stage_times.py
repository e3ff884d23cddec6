"""Where a plan's CPU time goes, over many paper scenarios: the medians of the planner's stage
timings (the RRT, the end-effector search, smoothing with the dense re-check, and the rest).

Plans the paper scenario of every seed of ``--seeds`` with adaptive-rrt under the work budget
of the issue's batch (``--max-iterations``) and a wall-clock guard (``--time-limit``), one after
the other in this process, and prints the medians and sums of the plans' ``timing`` (seconds of
wall clock per stage, which a single-threaded run makes its CPU time) and the median of the
end-effector checks. To compare two commits, run it for both at the same time, one per core.

    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 python scripts/stage_times.py --seeds 60000-60039
"""

from __future__ import annotations

import numpy as np

from mcdpr_gym.cli import float_in, int_at_least, script_parser
from mcdpr_gym.scenario import scenario_from_seed
from planners.cli import seeds_of_flag
from planners.collaborative import plan_scenario

STAGES = ("planning_time_s", "rrt_s", "ee_s", "smoothing_s")


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--seeds", default="60000-60039", help="scenario and planner seeds")
    ap.add_argument("--max-iterations", type=int_at_least(1), default=100_000,
                    help="work budget per plan (RRT iterations)")
    ap.add_argument("--time-limit", type=float_in(0.0, lo_open=True), default=60.0,
                    help="wall-clock guard per plan [s]")
    args = ap.parse_args()
    seeds = seeds_of_flag(args.seeds, "stage_times")
    if seeds is None:
        ap.exit(2)
    rows, checks, solved = [], [], 0
    for seed in seeds:
        plan = plan_scenario(scenario_from_seed(seed), "adaptive-rrt", seed=seed,
                             time_limit=args.time_limit, max_iterations=args.max_iterations)
        rows.append([plan.timing.get(k, 0.0) for k in STAGES])
        checks.append(plan.stats["ee_checks"])
        solved += plan.success
    r = np.array(rows)
    r = np.column_stack([r, r[:, 0] - r[:, 1:].sum(axis=1)])  # the rest: shortcut, tensions
    med, tot = np.median(r, axis=0), r.sum(axis=0)
    print(f"{len(rows)} plans ({solved} solved), seeds {args.seeds}")
    print("| | total | RRT | end-effector search | smoothing | rest |")
    print("|---|---:|---:|---:|---:|---:|")
    print("| median [s] | " + " | ".join(f"{v:.3f}" for v in med) + " |")
    print("| sum [s] | " + " | ".join(f"{v:.2f}" for v in tot) + " |")
    print(f"end-effector checks per plan, median: {np.median(checks):.0f}")


if __name__ == "__main__":
    main()
