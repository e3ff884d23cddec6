"""The end-effector search's slack fallback in PyBullet: plans it changes, replayed.

Where no end-effector cell keeps the whole eq. 5–6 slack at a waypoint, the search takes a cell
that keeps ``PlanOptions.fallback_slack`` of it (docs/planner.md, *Slack*) instead of giving up
the attempt. For every seed this plans the paper scenario twice, with the fallback (the default)
and without it (``fallback_slack = 1``), under the same work budget; where the two plans differ,
both are replayed in PyBullet. Prints one line per such seed and the counts; the seeds where the
plans are the same are only counted (the fallback did not fire).

Usage: ``python scripts/check_fallback_slack.py --seeds 21000-21099``.
"""

from __future__ import annotations

import argparse
import json
import sys

from tqdm import tqdm

from mcdpr_gym.scenario import scenario_from_seed
from planners.cli import seeds_of_flag
from planners.collaborative import PlanOptions, plan_scenario
from planners.replay import replay_plan

BUDGET = 100_000  # RRT iterations per plan (time limit 60 s): the same plan on any machine


def _outcome(plan) -> str:
    """``'no plan'`` or the PyBullet replay's end (``success``, ``tipping``, a constraint)."""
    if not plan.success:
        return "no plan"
    return replay_plan(plan, progress=False).termination


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", required=True, help="scenario seeds, e.g. 21000-21099 or 1,4,7")
    args = ap.parse_args(argv)
    seeds = seeds_of_flag(args.seeds, "check_fallback_slack")
    if seeds is None:
        return 2
    counts = {"same": 0, "changed": 0}
    ends: dict[str, dict[str, int]] = {"with": {}, "without": {}}
    for seed in tqdm(seeds, desc="plans", unit="seed"):
        scn = scenario_from_seed(seed)
        plans = {name: plan_scenario(scn, seed=seed, time_limit=60.0, max_iterations=BUDGET,
                                     options=PlanOptions(fallback_slack=share))
                 for name, share in (("with", PlanOptions().fallback_slack), ("without", 1.0))}
        docs = {name: json.dumps(p.to_dict(), sort_keys=True) for name, p in plans.items()}
        if docs["with"] == docs["without"]:
            counts["same"] += 1
            continue
        counts["changed"] += 1
        out = {name: _outcome(p) for name, p in plans.items()}
        for name, end in out.items():
            ends[name][end] = ends[name].get(end, 0) + 1
        tqdm.write(f"seed {seed}: with the fallback {out['with']} "
                   f"({plans['with'].stats['attempts']} attempts), without {out['without']} "
                   f"({plans['without'].stats['attempts']} attempts)")
    print(f"{len(seeds)} seeds: the fallback changed {counts['changed']} plans, "
          f"{counts['same']} the same")
    for name, e in ends.items():
        print(f"  {name} the fallback, the changed ones in PyBullet: "
              + (", ".join(f"{k} {v}" for k, v in sorted(e.items())) or "none"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
