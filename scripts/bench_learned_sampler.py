"""The learned RRT sampler against the adaptive sampler, on held-out scenarios.

1. Plan the paper scenarios of ``--train-seeds`` with the adaptive planner and train the CVAE of
   :mod:`agents.learned_sampler` on the successful plans' waypoints.
2. On the held-out scenarios of ``--test-seeds`` (never used for training), plan with λ in
   ``--lambdas`` (λ = 0 is the adaptive planner) and report per λ: success rate, and over the
   runs medians of the RRT's collision checks (base checks), nodes, RRT time and whole-plan CPU
   time (the decoder's inference, one batched pass per plan, included), with ratios to λ = 0.

Plans run on the execution layer (``--backend local|ray``, ``--jobs``; docs/scaling.md) and are
recorded in ``--work``: the same command run again plans nothing it has already planned.

    python scripts/bench_learned_sampler.py --train-seeds 0-999 --test-seeds 100000-100049 \\
        --work runs/sampler --jobs 2
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from pathlib import Path

from agents.learned_sampler import BETA, EvalTask, collect_plan_samples, run_eval_task, train_cvae
from mcdpr_gym.execution import run_journaled
from mcdpr_gym.io import atomic_target, file_digest
from planners.cli import parse_seeds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--train-seeds", default="0-29")
    ap.add_argument("--test-seeds", default="100000-100009")
    ap.add_argument("--lambdas", default="0,0.25,0.5,0.75")
    ap.add_argument("--time-limit", type=float, default=10.0, help="planning budget [s]")
    ap.add_argument("--epochs", type=int, default=200)
    ap.add_argument("--beta", type=float, default=BETA, help="the CVAE's KL weight")
    ap.add_argument("--work", type=Path, default=Path("runs/sampler"),
                    help="plans, journals and the trained CVAE (model.pt)")
    ap.add_argument("--model", type=Path, default=None,
                    help="evaluate this saved CVAE (e.g. checkpoints/sampler_cvae.pt) instead of "
                         "planning --train-seeds and training one")
    ap.add_argument("--backend", choices=("local", "ray"), default="local")
    ap.add_argument("--jobs", type=int, default=None, help="workers (default: all CPUs)")
    args = ap.parse_args()
    ex = {"backend": args.backend, "jobs": args.jobs}
    if args.model is not None:
        if not args.model.is_file():
            ap.error(f"--model {args.model}: no such file")
        model_path = args.model
    else:
        x, c, n_plans = collect_plan_samples(parse_seeds(args.train_seeds), args.work / "train",
                                             args.time_limit, **ex)
        t0 = time.perf_counter()
        model, losses = train_cvae(x, c, epochs=args.epochs, beta=args.beta)
        model_path = model.save(args.work / "model.pt")
        print(f"CVAE: {n_plans} training plans, {len(x)} configurations, loss "
              f"{losses[0]:.4f} -> {losses[-1]:.4f}, {time.perf_counter() - t0:.1f} s; "
              f"{model_path}")
    lambdas = [float(v) for v in args.lambdas.split(",")]
    test = parse_seeds(args.test_seeds)
    digest = file_digest(model_path)
    tasks = [EvalTask(s, lam, str(model_path), args.time_limit, digest)
             for s in test for lam in lambdas]
    rows = run_journaled(run_eval_task, tasks, [t.spec for t in tasks],
                         lambda i, msg: {"seed": tasks[i].seed, "lam": tasks[i].lam,
                                         "success": False, "cpu_s": math.nan, "error": msg},
                         journal=args.work / "eval.jsonl", desc="held-out plans", unit="plan",
                         **ex)
    by_lam = {lam: [r for r in rows if r["lam"] == lam] for lam in lambdas}
    keys = ("cpu_s", "rrt_s", "checks", "nodes")

    def median(values) -> float:
        finite = [v for v in values if v is not None and math.isfinite(v)]
        return statistics.median(finite) if finite else math.nan

    def med(rs: list[dict], k: str) -> float:
        return median(r.get(k) for r in rs)

    base = {k: med(by_lam[lambdas[0]], k) for k in keys}
    solved0 = {r["seed"] for r in by_lam[lambdas[0]] if r["success"]}
    lines = [f"{len(test)} held-out scenarios (seeds {test[0]}–{test[-1]}), time limit "
             f"{args.time_limit:g} s; model {model_path} (sha256 {digest[:12]}). Medians over all "
             f"runs (a failed run counts its whole budget); ratio = λ / λ={lambdas[0]:g}; "
             f"'both solved': median of the per-scenario ratios over the scenarios solved at "
             f"λ and at λ={lambdas[0]:g} (n of them).", "",
             "| λ | success [%] | base checks | nodes | RRT time [s] | CPU time [s] "
             "| checks ratio | CPU ratio | both solved: checks ratio | CPU ratio | n |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    ref = {r["seed"]: r for r in by_lam[lambdas[0]]}
    for lam in lambdas:
        r = by_lam[lam]
        m = {k: med(r, k) for k in keys}
        ok = 100.0 * sum(x["success"] for x in r) / len(r)
        both = [x for x in r if x["success"] and x["seed"] in solved0]
        ratio = {k: median(x[k] / ref[x["seed"]][k] for x in both if ref[x["seed"]][k] > 0)
                 for k in ("checks", "cpu_s")}
        lines.append(f"| {lam:g} | {ok:.0f} | {m['checks']:.0f} | {m['nodes']:.0f} "
                     f"| {m['rrt_s']:.2f} | {m['cpu_s']:.2f} | {m['checks'] / base['checks']:.2f} "
                     f"| {m['cpu_s'] / base['cpu_s']:.2f} | {ratio['checks']:.2f} "
                     f"| {ratio['cpu_s']:.2f} | {len(both)} |")
    text = "\n".join(lines) + "\n"
    print("\n" + text, end="")
    with atomic_target(args.work / "table.md") as tmp:
        Path(tmp).write_text(text)
    print(f"written {args.work / 'table.md'}")


if __name__ == "__main__":
    main()
