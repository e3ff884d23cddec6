"""Why plans need more than one attempt: the failed attempts' causes over paper seeds.

A plan whose smoothed trajectory fails the dense re-check after its repair rounds, or whose
end-effector search finds no cell, starts a new tree (docs/planner.md, *Dense re-check and
repair*): everything that attempt computed is lost. This plans every seed under a work budget
(the same plans on any machine) and counts the failed attempts by stage and constraint
(``stats.failed_attempts``), with the CPU time that the plans took.

Usage: ``python scripts/attempt_causes.py --seeds 60000-60079``.
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from collections import Counter

from tqdm import tqdm

from mcdpr_gym.scenario import scenario_from_seed
from planners.cli import seeds_of_flag
from planners.collaborative import plan_scenario

BUDGET = 100_000  # RRT iterations per plan (time limit 60 s): the same plan on any machine


def cause(failed: str) -> str:
    """A failed attempt's ``"stage: message"`` without its times and indices (``at t = 19.00 s``,
    ``at waypoint 26``), so that attempts failing the same way count together."""
    failed = re.sub(r" at t = [0-9.]+ s", "", failed)
    failed = re.sub(r" at waypoint [0-9]+", "", failed)
    return re.sub(r" after [0-9]+ iterations, [0-9]+ vertices", "", failed)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", required=True, help="scenario seeds, e.g. 60000-60079 or 1,4,7")
    args = ap.parse_args(argv)
    seeds = seeds_of_flag(args.seeds, "attempt_causes")
    if seeds is None:
        return 2
    causes: Counter[str] = Counter()
    attempts: Counter[int] = Counter()
    solved, cpu = 0, 0.0
    for seed in tqdm(seeds, desc="plans", unit="seed"):
        t0 = time.process_time()
        plan = plan_scenario(scenario_from_seed(seed), seed=seed, time_limit=60.0,
                             max_iterations=BUDGET)
        cpu += time.process_time() - t0
        solved += plan.success
        attempts[int(plan.stats["attempts"])] += 1
        causes.update(cause(f) for f in plan.stats.get("failed_attempts", []))
    print(f"{len(seeds)} seeds: {solved} solved, CPU {cpu:.1f} s in all; plans by attempts: "
          + ", ".join(f"{k}: {v}" for k, v in sorted(attempts.items())))
    print(f"{sum(causes.values())} failed attempts:")
    for text, n in causes.most_common():
        print(f"  {n:4d}  {text}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
