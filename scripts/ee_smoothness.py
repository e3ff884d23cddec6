"""What the end-effector DP's step cost costs in γ and buys in path length and duration.

``PlanOptions.ee_step_weight`` (docs/planner.md, "End-effector smoothness"), on the same
scenarios.

Each seed is planned as ``mcdpr batch`` plans it, once per weight; the table gives, per weight,
the planning success, the mean over the scenarios solved at every weight of the average γ, the
end-effector's path length [m] and the trajectory's duration [s].

    python scripts/ee_smoothness.py --seeds 21000-21199 --weights 0,5 --jobs 2
"""

from __future__ import annotations

from multiprocessing import Pool

import numpy as np
from tqdm import tqdm

from mcdpr_gym.cli import float_in, int_at_least, numbers_of, script_parser
from planners.cli import seeds_of_flag


def run(task: tuple[int, float, float]) -> dict:
    """Plan seed ``task[0]`` with step weight ``task[1]`` [1/m²] and time limit ``task[2]`` [s]."""
    from mcdpr_gym.scenario import scenario_from_seed
    from planners.collaborative import PlanOptions, plan_scenario

    seed, weight, limit = task
    plan = plan_scenario(scenario_from_seed(seed), "adaptive-rrt", seed=seed, time_limit=limit,
                         options=PlanOptions(ee_step_weight=weight))
    row = {"seed": seed, "weight": weight, "success": plan.success}
    if plan.success:
        ee = np.asarray(plan.trajectory["ee"])
        row.update(gamma=plan.gamma_avg, duration=plan.duration,
                   ee_length=float(np.linalg.norm(np.diff(ee, axis=0), axis=1).sum()))
    return row


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--seeds", required=True, help="scenario seeds, e.g. 21000-21199")
    ap.add_argument("--weights", type=numbers_of(float_in(0.0)), default="0,5",
                    help="step weights [1/m²], comma-separated")
    ap.add_argument("--time-limit", type=float_in(0.0, lo_open=True), default=10.0,
                    help="planning budget [s]")
    ap.add_argument("--jobs", type=int_at_least(1), default=1, help="worker processes")
    args = ap.parse_args()
    weights = args.weights
    seeds = seeds_of_flag(args.seeds, "ee_smoothness")
    if seeds is None:
        ap.exit(2)
    tasks = [(s, w, args.time_limit) for s in seeds for w in weights]
    with Pool(args.jobs) as pool:
        rows = list(tqdm(pool.imap(run, tasks), total=len(tasks), desc="plans"))
    solved = {w: {r["seed"] for r in rows if r["weight"] == w and r["success"]} for w in weights}
    common = set.intersection(*solved.values())
    print("| step weight [1/m²] | success | mean γ | end-effector path [m] | duration [s] |"
          "\n|---:|---:|---:|---:|---:|")
    for w in weights:
        mine = [r for r in rows if r["weight"] == w and r["seed"] in common]
        n = sum(1 for r in rows if r["weight"] == w)
        print(f"| {w:g} | {len(solved[w])}/{n} | {np.mean([r['gamma'] for r in mine]):.4f} | "
              f"{np.mean([r['ee_length'] for r in mine]):.2f} | "
              f"{np.mean([r['duration'] for r in mine]):.1f} |")
    print(f"(means over the {len(common)} scenarios solved at every weight)")


if __name__ == "__main__":
    main()
