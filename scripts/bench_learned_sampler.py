"""The learned RRT sampler against the adaptive sampler, on held-out scenarios.

1. Plan the paper scenarios of ``--train-seeds`` with the adaptive planner and train the CVAE of
   :mod:`agents.learned_sampler` on the successful plans' waypoints.
2. On the held-out scenarios of ``--test-seeds`` (never used for training), plan with λ in
   ``--lambdas`` (λ = 0 is the adaptive planner) and report per λ: success rate, and over the
   runs medians of the RRT's collision checks (base checks), nodes, RRT time and whole-plan CPU
   time (the decoder's inference, one batched pass per plan, included), with ratios to λ = 0.

    python scripts/bench_learned_sampler.py --train-seeds 0-99 --test-seeds 100000-100019
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from tqdm import tqdm

from agents.learned_sampler import LearnedSampler, plan_samples, train_cvae
from mcdpr_gym.scenario import scenario_from_seed
from planners.collaborative import plan_scenario


def seeds_arg(text: str) -> list[int]:
    lo, _, hi = text.partition("-")
    return list(range(int(lo), int(hi) + 1)) if hi else [int(s) for s in text.split(",")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train-seeds", default="0-29")
    ap.add_argument("--test-seeds", default="100000-100009")
    ap.add_argument("--lambdas", default="0,0.25,0.5,0.75")
    ap.add_argument("--time-limit", type=float, default=10.0, help="planning budget [s]")
    ap.add_argument("--epochs", type=int, default=200)
    ap.add_argument("--save", default=None, metavar="MODEL.pt", help="keep the trained CVAE")
    args = ap.parse_args()
    xs, cs = [], []
    for seed in tqdm(seeds_arg(args.train_seeds), desc="training plans"):
        plan = plan_scenario(scenario_from_seed(seed), seed=seed, time_limit=args.time_limit)
        if plan.success:
            x, c = plan_samples(plan)
            xs.append(x)
            cs.append(c)
    t0 = time.perf_counter()
    model, losses = train_cvae(np.concatenate(xs), np.concatenate(cs), epochs=args.epochs)
    print(f"CVAE: {len(xs)} training plans, {sum(len(x) for x in xs)} configurations, loss "
          f"{losses[0]:.4f} -> {losses[-1]:.4f}, {time.perf_counter() - t0:.1f} s")
    if args.save:
        model.save(args.save)
    lambdas = [float(v) for v in args.lambdas.split(",")]
    rows: dict[float, list[dict]] = {lam: [] for lam in lambdas}
    for seed in tqdm(seeds_arg(args.test_seeds), desc="held-out scenarios"):
        scn = scenario_from_seed(seed)
        for lam in lambdas:
            sampler = LearnedSampler(model, scn, lam=lam) if lam > 0 else None
            cpu0 = time.process_time()
            plan = plan_scenario(scn, seed=seed, time_limit=args.time_limit, sampler=sampler)
            rows[lam].append({"success": plan.success, "cpu_s": time.process_time() - cpu0,
                              "rrt_s": plan.timing.get("rrt_s", np.nan),
                              "checks": plan.stats.get("base_checks", 0),
                              "nodes": plan.stats.get("nodes", 0)})
    base = {k: statistics.median(r[k] for r in rows[lambdas[0]])
            for k in ("cpu_s", "rrt_s", "checks", "nodes")}
    print(f"\n{len(seeds_arg(args.test_seeds))} held-out scenarios, time limit "
          f"{args.time_limit:g} s; medians over all runs; ratio = λ / λ={lambdas[0]:g}")
    print("| λ | success [%] | base checks | nodes | RRT time [s] | CPU time [s] | checks ratio "
          "| CPU ratio |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for lam in lambdas:
        r = rows[lam]
        med = {k: statistics.median(x[k] for x in r) for k in ("cpu_s", "rrt_s", "checks",
                                                                "nodes")}
        ok = 100.0 * sum(x["success"] for x in r) / len(r)
        print(f"| {lam:g} | {ok:.0f} | {med['checks']:.0f} | {med['nodes']:.0f} "
              f"| {med['rrt_s']:.2f} | {med['cpu_s']:.2f} | {med['checks'] / base['checks']:.2f} "
              f"| {med['cpu_s'] / base['cpu_s']:.2f} |")


if __name__ == "__main__":
    main()
