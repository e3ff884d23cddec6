"""Does the planner expert reach the goals in the environments, and how well does it track?

For each scenario seed: plan at reset (``expert="adaptive-rrt"``), then follow
``env.unwrapped.expert_action()`` until the episode ends. Reports the outcome, the episode's
simulated time, and the tracking errors against the plan (at its own timing): the worst base
column and the end-effector [cm] (max and mean over the episode), next to the paper's
CoppeliaSim figures (max 2.8 cm bases, 4.1 cm end-effector).

    python scripts/check_expert.py --seeds 0-9 --backend bullet
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np
from tqdm import tqdm

import mcdpr_gym  # noqa: F401  (registers the envs)
from mcdpr_gym.cli import float_in, script_parser
from planners.cli import seeds_of_flag
from planners.registry import PLANNERS

IDS = {"bullet": "mcdpr_gym/MCDPR-v0", "kinematic": "mcdpr_gym/MCDPRKinematic-v0"}


def run(env_id: str, seed: int, planner: str, margins: dict | None = None) -> dict:
    """One expert episode; ``margins``: the expert's planning margins (``tip_margin`` [N·m],
    ``wrench_slack`` [N]) where not its defaults."""
    env = gym.make(env_id, expert=planner, expert_options=margins or {})
    t0 = time.perf_counter()
    env.reset(seed=seed, options={"scenario_seed": seed})
    u = env.unwrapped
    plan_s = time.perf_counter() - t0
    tracker = u.expert.tracker
    if tracker is None:
        env.close()
        return {"seed": seed, "end": "no plan: " + u.expert.plan.message, "plan_s": plan_s}
    base, ee = [], []
    while True:
        _, _, term, trunc, info = env.step(u.expert_action())
        b, e = tracker.errors(u.state["time"], u.state)
        base.append(b)
        ee.append(e)
        if term or trunc:
            break
    env.close()
    return {"seed": seed, "end": info["termination"] or "time limit", "plan_s": plan_s,
            "sim_s": u.state["time"], "wall_s": time.perf_counter() - t0,
            "base_max": 100 * max(base), "base_mean": 100 * np.mean(base),
            "ee_max": 100 * max(ee), "ee_mean": 100 * np.mean(ee)}


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--seeds", default="0-4", help="scenario seeds, '0-9' or '1,4,7'")
    ap.add_argument("--backend", choices=sorted(IDS), default="bullet",
                    help="the env the expert runs in")
    ap.add_argument("--planner", default="adaptive-rrt", choices=list(PLANNERS),
                    help="the expert's planner")
    ap.add_argument("--tip-margin", type=float_in(0.0, 100.0), default=None,
                    help="expert's tipping margin [N·m] (default: the preset's, 17)")
    ap.add_argument("--wrench-slack", type=float_in(0.0), default=None,
                    help="expert's wrench slack [N] (default: 6)")
    args = ap.parse_args()
    margins = {k: v for k, v in (("tip_margin", args.tip_margin),
                                 ("wrench_slack", args.wrench_slack)) if v is not None}
    seeds = seeds_of_flag(args.seeds, "check_expert")
    if seeds is None:
        ap.exit(2)
    rows = [run(IDS[args.backend], s, args.planner, margins)
            for s in tqdm(seeds, desc="episodes")]
    print(f"{'seed':>4} {'end':<16} {'sim s':>6} {'wall s':>6} {'base max':>8} {'mean':>6} "
          f"{'ee max':>7} {'mean':>6}   [cm]")
    for r in rows:
        if "sim_s" not in r:
            print(f"{r['seed']:>4} {r['end']}")
            continue
        print(f"{r['seed']:>4} {r['end']:<16} {r['sim_s']:6.1f} {r['wall_s']:6.1f} "
              f"{r['base_max']:8.2f} {r['base_mean']:6.2f} {r['ee_max']:7.2f} {r['ee_mean']:6.2f}")
    done = [r for r in rows if r["end"] == "success"]
    print(f"success {len(done)}/{len(rows)}")
    if done:
        print(f"over successful episodes: base max {max(r['base_max'] for r in done):.2f} cm "
              f"(paper 2.8), end-effector max {max(r['ee_max'] for r in done):.2f} cm (paper 4.1)")


if __name__ == "__main__":
    main()
