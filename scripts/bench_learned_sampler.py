"""The learned RRT sampler against the plain adaptive search (λ = 0) and against the
visibility-graph heuristic, on held-out scenarios, with the same planner seeds and budgets.

Every run is the collaborative planner's base search (adaptive-rrt, compiled loop, witnesses)
on the scenario of one test seed of ``--preset`` (``paper``, or the harder families
``paper-dense`` and ``paper-narrow``), stopped by the work budget ``--max-iterations`` (the
wall-clock ``--time-limit`` is a guard), so the figures do not depend on the machine's load.
A sampler run draws a pool of ``--pool`` proposals once (the model's batched inference, or the
heuristic's graph search), rejects the invalid ones in the compiled checker, and mixes the rest
with Algorithm 2 at λ. Its CPU time includes the pool; its collision checks include the
rejection's. A failed run counts with what it spent: its full budget.

Writes, in ``--work`` (journaled: the same command run again plans nothing again):

* ``summary.json``: the learned sampler, one entry per λ:
  ``{"lambda", "success_rate", "median_collision_checks", "median_cpu_s"}`` plus ``runs``,
  ``median_iterations`` and the ratios to λ = 0;
* ``heuristic.json``: the same for the visibility-graph sampler (λ = 0 is shared);
* ``oracle.json``: the same for an upper-bound reference that no one can run, the pool of a
  solved path of the same scenario (``agents.sampler_data.oracle_pool``; its making is not
  counted): what the best possible proposal distribution would give under this mixing;
* ``walk.json`` (with ``--walk``): the same for searches that first walk a proposal's
  routes into the tree with Algorithm 1's own checked steps (:meth:`planners.rrt.BaseRRT.walk`)
  and then run Algorithm 2 (λ = 0): one entry per source (``"sampler"``: ``learned``, a route
  model's draws; ``visibility``, the visibility route; ``oracle``, the solved path);
* ``runs.csv``: one row per run.

    python scripts/bench_learned_sampler.py --model checkpoints/sampler_flow.pt \\
        --preset paper --test-seeds 100000-100199 --work runs/sampler-eval/paper --jobs 2
"""

from __future__ import annotations

import argparse
import csv
import io
import statistics
import sys
from pathlib import Path

from agents.learned_sampler import load_model
from agents.sampler_data import MAX_ITERATIONS, TIME_LIMIT, EvalTask, run_eval_task
from mcdpr_gym.cli import float_in, int_at_least, numbers_of, script_parser
from mcdpr_gym.config import PRESETS
from mcdpr_gym.execution import run_journaled
from mcdpr_gym.io import check_writable_dir, file_digest, write_json_atomic, write_text_atomic
from planners.cli import parse_seeds

FIELDS = ("seed", "preset", "sampler", "lam", "walk", "success", "iterations", "checks", "cpu_s",
          "pool_s", "pool_kept", "nodes", "error")


def _weights(text: str) -> list[float]:
    """An argparse ``type``: comma-separated mixing weights in [0, 1]; ``''`` for none."""
    return numbers_of(float_in(0.0, 1.0))(text) if text.strip() else []


WALK_SOURCES = ("learned", "visibility", "oracle")


def _sources(text: str) -> list[str]:
    """``--walk``: comma-separated proposal sources, each once."""
    out = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in out if t not in WALK_SOURCES]
    if bad or len(set(out)) != len(out):
        raise argparse.ArgumentTypeError(
            f"{text!r}: expected distinct names of {', '.join(WALK_SOURCES)}")
    return out


def _params(texts: list[str], preset: str) -> tuple[tuple[str, object], ...]:
    """``--param NAME=VALUE`` flags (values read as YAML) as sorted pairs, checked against the
    preset's parameters (``ValueError`` naming the flag otherwise)."""
    import yaml

    from mcdpr_gym.config import get_preset

    out = {}
    for text in texts:
        name, sep, value = text.partition("=")
        if not sep or not name:
            raise ValueError(f"--param {text!r}: expected NAME=VALUE, e.g. edge_room=0")
        out[name.strip()] = yaml.safe_load(value)
    try:
        get_preset(preset).with_params(out)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"--param: {exc}") from None
    return tuple(sorted(out.items()))


def summarise(rows: list[dict], lams: list[float], base: list[dict]) -> list[dict]:
    """One entry per λ; medians over all runs (a failed run counts its full budget)."""
    def med(rs: list[dict], key: str) -> float:
        return float(statistics.median(r[key] for r in rs))

    out = []
    ref = {k: med(base, k) for k in ("checks", "cpu_s")} if base else {}
    for lam in lams:
        rs = base if lam == 0 else [r for r in rows if r["lam"] == lam]
        if not rs:
            continue
        e = {"lambda": lam, "success_rate": sum(r["success"] for r in rs) / len(rs),
             "median_collision_checks": med(rs, "checks"), "median_cpu_s": med(rs, "cpu_s"),
             "runs": len(rs), "median_iterations": med(rs, "iterations")}
        if ref:
            e["checks_ratio_to_lambda0"] = e["median_collision_checks"] / ref["checks"]
            e["cpu_ratio_to_lambda0"] = e["median_cpu_s"] / ref["cpu_s"]
        out.append(e)
    return out


def table(name: str, entries: list[dict]) -> str:
    lines = [f"{name}: λ | success | median checks | median CPU [s] | checks/λ0 | CPU/λ0"]
    for e in entries:
        lines.append(f"  {e['lambda']:<5g} | {e['success_rate']:.3f} | "
                     f"{e['median_collision_checks']:9.0f} | {e['median_cpu_s']:.4f} | "
                     f"{e.get('checks_ratio_to_lambda0', float('nan')):.3f} | "
                     f"{e.get('cpu_ratio_to_lambda0', float('nan')):.3f}")
    return "\n".join(lines)


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--model", type=Path, required=True,
                    help="a saved learned-sampler model, e.g. checkpoints/sampler_flow.pt")
    ap.add_argument("--preset", default="paper", choices=sorted(PRESETS),
                    help="scene family of the test scenarios")
    ap.add_argument("--test-seeds", default="100000-100199",
                    help="held-out scenario seeds (never in the training data: those are 0-10999)")
    ap.add_argument("--lambdas", type=_weights, default="0,0.25,0.5,0.75",
                    help="mixing weights of the model")
    ap.add_argument("--heuristic-lambdas", type=_weights, default="0.25,0.5",
                    help="mixing weights of the visibility-graph sampler ('' for none)")
    ap.add_argument("--oracle-lambdas", type=_weights, default="0.25,0.5,0.75",
                    help="mixing weights of the oracle reference, a solved path of the same "
                         "scenario as the pool ('' for none)")
    ap.add_argument("--walk", type=_sources, default="",
                    help="proposal sources whose routes are walked into the tree before the "
                         "search, of learned (needs a route model), visibility, oracle "
                         "(comma-separated; '' for none)")
    ap.add_argument("--pool", type=int_at_least(1), default=512, help="proposals drawn per search")
    ap.add_argument("--max-iterations", type=int_at_least(1), default=MAX_ITERATIONS,
                    help="work budget per search [RRT iterations]")
    ap.add_argument("--time-limit", type=float_in(0.0, lo_open=True), default=TIME_LIMIT,
                    help="wall-clock guard per search [s]")
    ap.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="a planner parameter override by its plan-file name (repeatable), "
                         "e.g. --param edge_room=0; see mcdpr info")
    ap.add_argument("--work", type=Path, required=True, help="journal and outputs")
    ap.add_argument("--backend", choices=("local", "ray"), default="local",
                    help="where the searches run: local processes or a Ray cluster")
    ap.add_argument("--jobs", type=int_at_least(1), default=None,
                    help="workers (default: all CPUs)")
    args = ap.parse_args()
    if not args.model.is_file():
        ap.error(f"--model {args.model}: no such file")
    if not args.lambdas:
        ap.error("--lambdas: expected at least one mixing weight")
    lams, hlams, olams = args.lambdas, args.heuristic_lambdas, args.oracle_lambdas
    try:
        seeds = parse_seeds(args.test_seeds)
    except ValueError as exc:
        ap.error(f"--test-seeds {args.test_seeds!r}: {exc}")
    if min(seeds) < 11000 and args.preset == "paper":
        ap.error("--test-seeds: seeds below 11000 are training scenes of the paper preset")
    try:
        params = _params(args.param, args.preset)
    except ValueError as exc:
        ap.error(str(exc))
    try:
        model = load_model(args.model)  # not a sampler model: exit 2 before any search
    except ValueError as exc:
        ap.error(f"--model {exc}")
    if "learned" in args.walk and model.kind != "route":
        ap.error(f"--walk learned: --model {args.model} is a {model.kind!r} model; walking "
                 "needs a route model (train_learned_sampler.py --models route)")
    try:
        check_writable_dir(args.work, "--work")
    except ValueError as exc:
        ap.error(str(exc))
    digest = file_digest(args.model)
    common = {"pool": args.pool, "max_iterations": args.max_iterations,
              "time_limit": args.time_limit, "params": params}
    tasks = [EvalTask(s, args.preset, "learned", 0.0, **common) for s in seeds]
    tasks += [EvalTask(s, args.preset, "learned", lam, str(args.model), digest, **common)
              for lam in lams if lam > 0 for s in seeds]
    tasks += [EvalTask(s, args.preset, "visibility", lam, **common)
              for lam in hlams if lam > 0 for s in seeds]
    tasks += [EvalTask(s, args.preset, "oracle", lam, **common)
              for lam in olams if lam > 0 for s in seeds]
    tasks += [EvalTask(s, args.preset, src, 0.0, *((str(args.model), digest)
                                                   if src == "learned" else ()),
                       **common, walk=True)
              for src in args.walk for s in seeds]
    rows = run_journaled(run_eval_task, tasks, [t.spec for t in tasks],
                         lambda i, msg: {**tasks[i].spec, "success": False, "error": msg},
                         journal=args.work / "runs.jsonl", desc="held-out searches",
                         unit="search", backend=args.backend, jobs=args.jobs)
    failed = [r for r in rows if r.get("error")]
    if failed:
        print(f"{len(failed)} runs raised, e.g. {failed[0]['error']}", file=sys.stderr)
        raise SystemExit(1)
    walked = [r for r in rows if r.get("walk")]
    rows = [r for r in rows if not r.get("walk")]
    base = [r for r in rows if r["lam"] == 0]
    learned = summarise([r for r in rows if r["sampler"] == "learned"], lams, base)
    heur = summarise([r for r in rows if r["sampler"] == "visibility"], [0.0, *hlams], base)
    walks = [{"sampler": src, "walk": True, **e} for src in args.walk
             for e in summarise([], [0.0], [r for r in walked if r["sampler"] == src])]
    plain = summarise([], [0.0], base)[0]  # λ = 0 runs always, whatever --lambdas says
    for e in walks:  # the ratios to the plain search, not to the walk's own λ = 0
        for key, col in (("checks_ratio_to_lambda0", "median_collision_checks"),
                         ("cpu_ratio_to_lambda0", "median_cpu_s")):
            e[key] = e[col] / plain[col]
    write_json_atomic(args.work / "summary.json", learned)
    oracle = summarise([r for r in rows if r["sampler"] == "oracle"], [0.0, *olams], base)
    write_json_atomic(args.work / "heuristic.json", heur)
    write_json_atomic(args.work / "oracle.json", oracle)
    if walks:
        write_json_atomic(args.work / "walk.json", walks)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=FIELDS, extrasaction="ignore")
    w.writeheader()
    w.writerows(rows + walked)
    write_text_atomic(args.work / "runs.csv", buf.getvalue())
    print(f"{args.preset}, {len(seeds)} held-out scenarios, budget {args.max_iterations} "
          f"iterations, pool {args.pool}")
    print(table("learned", learned))
    print(table("visibility", heur))
    print(table("oracle (a solved path of the same scene; an upper bound)", oracle))
    for e in walks:
        print(table(f"{e['sampler']} routes walked first, then λ = 0", [e]))


if __name__ == "__main__":
    main()
