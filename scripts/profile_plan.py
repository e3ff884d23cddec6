"""Where the time of one plan goes: stage timings and the functions that take the most time.

Plans the paper scenario of ``--seed`` once under cProfile and prints the plan's stage timings
(``rrt_s``, ``ee_s``, ``smoothing_s``), its statistics, and the ``--top`` functions by cumulative
and by own time.

Usage: ``python scripts/profile_plan.py --seed 2 --planner adaptive-rrt --top 15``.
"""

from __future__ import annotations

import cProfile
import io
import pstats

from mcdpr_gym.cli import float_in, int_at_least, script_parser
from mcdpr_gym.scenario import scenario_from_seed
from planners.collaborative import plan_scenario
from planners.registry import PLANNERS


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--seed", type=int_at_least(0), default=2, help="scenario and planner seed")
    ap.add_argument("--planner", default="adaptive-rrt", choices=list(PLANNERS),
                    help="planner name")
    ap.add_argument("--time-limit", type=float_in(0.0, lo_open=True), default=30.0,
                    help="budget [s]")
    ap.add_argument("--top", type=int_at_least(1), default=15,
                    help="functions listed per ordering")
    args = ap.parse_args()
    scenario = scenario_from_seed(args.seed)
    prof = cProfile.Profile()
    plan = prof.runcall(plan_scenario, scenario, args.planner, seed=args.seed,
                        time_limit=args.time_limit)
    print(f"success {plan.success}  {plan.message}")
    print("timing [s]: " + ", ".join(f"{k} {v:.3f}" for k, v in plan.timing.items()))
    print("stats: " + ", ".join(f"{k} {v}" for k, v in plan.stats.items()))
    for order in ("cumulative", "tottime"):
        buf = io.StringIO()
        pstats.Stats(prof, stream=buf).strip_dirs().sort_stats(order).print_stats(args.top)
        text = buf.getvalue()
        print(f"\n--- by {order} ---")
        print(text[text.index("ncalls"):].rstrip())


if __name__ == "__main__":
    main()
