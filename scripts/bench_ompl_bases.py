"""OMPL's RRTConnect on the bases alone against our compiled base search and our full plan, on
the same scenarios: how far the compiled core has come against a C++ planner driven through
Python callbacks.

For every seed, in one process, with the checker of :func:`planners.collaborative.plan_scenario`
(:func:`planners.collaborative.planning_checker`)
(paper preset, its margins and clearance):

* ``ompl_cpu_s``: CPU time of OMPL's own search (``SimpleSetup.solve`` of RRTConnect in the 8-D
  base space, with our exact state check as its Python validity callback, range 2η, stopped at
  the first exact solution or ``--time-limit``); no simplification, no check of its path's
  edges: the base search alone;
* ``ours_rrt_cpu_s``: CPU time of our base search (adaptive RRT, compiled loop, end-effector
  witnesses included), the same seed's generator;
* ``ours_plan_cpu_s``: the full plan's CPU time of that seed, solved plans only: with
  ``--plan``, planned here right after the two searches (adaptive-rrt, ``--time-limit`` and the
  batch's work budget of 100 000 iterations), so that all three figures share one machine
  state; with ``--runs-csv``, taken from a ``mcdpr batch`` of adaptive-rrt (its
  ``planning_time_s``), which may have run on a differently loaded machine.

Prints medians and the ratios of ours to OMPL's, and writes ``--out`` (CSV).

    python scripts/bench_ompl_bases.py --seeds 60000-60999 --plan \\
        --out results/compiled-core/ompl_bases.csv
"""

from __future__ import annotations

import csv
import io
import statistics
import time
from pathlib import Path

import numpy as np

from agents.sampler_data import search_checker
from mcdpr_gym.cli import float_in, script_parser
from mcdpr_gym.io import check_output_file, write_text_atomic
from mcdpr_gym.scenario import scenario_from_seed
from planners.baselines.ompl_bases import OMPLBasePlanner, OMPLSampler, ompl_modules
from planners.batch import read_runs_csv
from planners.cli import seeds_of_flag
from planners.collaborative import plan_scenario
from planners.registry import make_base_planner


def ompl_search(seed: int, time_limit: float) -> tuple[bool, float]:
    """(exact solution found, CPU seconds) of OMPL RRTConnect's search alone."""
    ob, og, ou = ompl_modules()
    chk = search_checker(seed, "paper")
    planner = OMPLBasePlanner(chk, chk.preset, OMPLSampler())
    ou.setLogLevel(ou.LOG_NONE)
    ou.RNG.setSeed(int(np.random.default_rng(seed).integers(1, 2**31 - 1)))
    ss = planner._setup(ob, og)
    pdef = ss.getProblemDefinition()
    ptc = ob.plannerOrTerminationCondition(ob.timedPlannerTerminationCondition(time_limit),
                                           ob.exactSolnPlannerTerminationCondition(pdef))
    t0 = time.process_time()
    ss.solve(ptc)
    return bool(ss.haveExactSolutionPath()), time.process_time() - t0


def our_search(seed: int, time_limit: float) -> tuple[bool, float]:
    """(success, CPU seconds) of our base search (adaptive RRT, compiled loop)."""
    chk = search_checker(seed, "paper")
    rrt = make_base_planner("adaptive-rrt", chk, chk.preset, None)
    t0 = time.process_time()
    res = rrt.solve(np.random.default_rng(seed), time_limit)
    return bool(res.success), time.process_time() - t0


PLAN_ITERATIONS = 100_000  # the work budget of the issue's `mcdpr batch --max-iterations`


def our_plan(seed: int, time_limit: float) -> tuple[bool, float]:
    """(success, CPU seconds) of our full plan of the seed's paper scenario (adaptive RRT)."""
    scenario = scenario_from_seed(seed)
    t0 = time.process_time()
    plan = plan_scenario(scenario, "adaptive-rrt", seed=seed, time_limit=time_limit,
                         max_iterations=PLAN_ITERATIONS)
    return plan.success, time.process_time() - t0


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--seeds", default="60000-60099", help="scenario seeds")
    ap.add_argument("--time-limit", type=float_in(0.0, lo_open=True), default=10.0,
                    help="per search (and per plan with --plan) [s]")
    ap.add_argument("--runs-csv", type=Path, default=None,
                    help="runs.csv of a mcdpr batch of adaptive-rrt on the same seeds")
    ap.add_argument("--plan", action="store_true",
                    help="also make every seed's full plan here, right after the two searches "
                         "(instead of reading its time from --runs-csv)")
    ap.add_argument("--out", type=Path, default=None, help="per-seed CSV")
    args = ap.parse_args()
    if args.plan and args.runs_csv is not None:
        ap.error("--plan and --runs-csv: give one of them (the full plan's time comes from one)")
    plan_cpu: dict[int, float] = {}
    try:
        if args.out is not None:
            check_output_file(args.out, "--out")
        runs = [] if args.runs_csv is None else read_runs_csv(args.runs_csv)
    except ValueError as exc:
        ap.error(str(exc))
    for row in runs:
        if row.get("planner") == "adaptive-rrt" and row["success"] and row["seed"] is not None:
            plan_cpu[row["seed"]] = row["planning_time_s"]
    from tqdm import tqdm

    seeds = seeds_of_flag(args.seeds, "bench_ompl_bases")
    if seeds is None:
        ap.exit(2)
    rows = []
    for seed in tqdm(seeds, desc="seeds", unit="seed"):
        ok_o, cpu_o = ompl_search(seed, args.time_limit)
        ok_r, cpu_r = our_search(seed, args.time_limit)
        if args.plan:
            ok_p, cpu_p = our_plan(seed, args.time_limit)
            if ok_p:
                plan_cpu[seed] = cpu_p
        rows.append({"seed": seed, "ompl_solved": ok_o, "ompl_cpu_s": cpu_o,
                     "ours_rrt_solved": ok_r, "ours_rrt_cpu_s": cpu_r,
                     "ours_plan_cpu_s": plan_cpu.get(seed, float("nan"))})
    med = {k: statistics.median(r[k] for r in rows if np.isfinite(r[k]))
           for k in ("ompl_cpu_s", "ours_rrt_cpu_s", "ours_plan_cpu_s")
           if any(np.isfinite(r[k]) for r in rows)}
    print(f"{len(rows)} scenarios: OMPL RRTConnect solved "
          f"{sum(r['ompl_solved'] for r in rows)}, our base search "
          f"{sum(r['ours_rrt_solved'] for r in rows)}")
    for k, v in med.items():
        print(f"  median {k}: {v:.4f}")
    if "ours_plan_cpu_s" in med:
        print(f"  ratio median full plan / median OMPL base search: "
              f"{med['ours_plan_cpu_s'] / med['ompl_cpu_s']:.2f}")
    print(f"  ratio median our base search / median OMPL base search: "
          f"{med['ours_rrt_cpu_s'] / med['ompl_cpu_s']:.2f}")
    if args.out is not None:
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
        write_text_atomic(args.out, buf.getvalue())


if __name__ == "__main__":
    main()
