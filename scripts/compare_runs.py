"""Two batches of the same seeds side by side: each one's success and CPU time (median, p90,
p99, mean), iterations and collision checks, then the per-seed ratio of CPU times and how many
seeds ended alike.

For a change measured as a pair: ``mcdpr batch`` of the same seeds and budgets for the commit
before and the commit after, run at the same time (one per core), so that both see the same
machine; then

    python scripts/compare_runs.py before/runs.csv after/runs.csv --planner adaptive-rrt

A seed ends alike when its success, iterations and average γ are equal in both (under a work
budget, what the machine's load cannot change). Exit code 2 with one line on bad input.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mcdpr_gym.cli import script_parser
from planners.batch import read_runs_csv


def _rows(path: Path, planner: str) -> dict[int, dict[str, Any]]:
    """The runs of ``planner`` in ``path`` by seed; ``ValueError`` naming the file when none."""
    rows = {r["seed"]: r for r in read_runs_csv(path) if r.get("planner") == planner}
    if not rows:
        raise ValueError(f"{path}: no runs of planner {planner!r}")
    return rows


def summary_line(name: str, rows: list[dict[str, Any]]) -> str:
    """One table row: solved share, CPU median / p90 / p99 / mean [s], mean iterations, median
    collision checks."""
    t = np.array([np.nan if r["planning_time_s"] is None else r["planning_time_s"]
                  for r in rows], dtype=float)
    ok = np.array([bool(r["success"]) for r in rows])
    its = np.array([np.nan if r["iterations"] is None else r["iterations"] for r in rows],
                   dtype=float)
    checks = np.array([np.nan if r["collision_checks"] is None else r["collision_checks"]
                       for r in rows], dtype=float)
    return (f"| {name} | {100 * ok.mean():.1f} % | {np.nanmedian(t):.3f} s | "
            f"{np.nanpercentile(t, 90):.3f} s | {np.nanpercentile(t, 99):.3f} s | "
            f"{np.nanmean(t):.3f} s | {np.nanmean(its):.0f} | {np.nanmedian(checks):.0f} |")


def same(x: Any, y: Any) -> bool:
    """Equal, NaN equal to NaN (the γ of a failed run)."""
    return bool(x == y or (isinstance(x, float) and isinstance(y, float) and np.isnan(x)
                           and np.isnan(y)))


def ratios(a: dict[int, dict[str, Any]], b: dict[int, dict[str, Any]], seeds: list[int],
           key: str) -> np.ndarray:
    """``b[s][key] / a[s][key]`` over the seeds where both are positive numbers (a run that
    failed before planning records no checks)."""
    def ok(v: Any) -> bool:
        return isinstance(v, (int, float)) and np.isfinite(v) and v > 0

    return np.array([b[s][key] / a[s][key] for s in seeds if ok(a[s][key]) and ok(b[s][key])])


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("before", type=Path, help="runs.csv of the first batch")
    ap.add_argument("after", type=Path, help="runs.csv of the second batch")
    ap.add_argument("--planner", default="adaptive-rrt", help="the planner compared")
    args = ap.parse_args()
    try:
        a, b = _rows(args.before, args.planner), _rows(args.after, args.planner)
    except ValueError as exc:
        ap.error(str(exc))
    seeds = sorted(set(a) & set(b))
    if not seeds:
        ap.error(f"{args.before}, {args.after}: no seed in both")
    print(f"{len(seeds)} seeds in both ({args.planner})\n")
    print("| batch | solved | CPU median | p90 | p99 | mean | iterations, mean | checks, median |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    print(summary_line(str(args.before), [a[s] for s in seeds]))
    print(summary_line(str(args.after), [b[s] for s in seeds]))
    ratio, checks = ratios(a, b, seeds, "planning_time_s"), ratios(a, b, seeds, "collision_checks")
    print(f"\nper seed, CPU after / before: median {np.median(ratio):.3f} "
          f"(p10 {np.percentile(ratio, 10):.3f}, p90 {np.percentile(ratio, 90):.3f}; "
          f"{len(ratio)} seeds); collision checks after / before: median "
          f"{np.median(checks) if len(checks) else float('nan'):.3f}")
    keys = ("success", "iterations", "gamma_avg")
    alike = [s for s in seeds if all(same(a[s][k], b[s][k]) for k in keys)]
    differ = [s for s in seeds if s not in set(alike)]
    print(f"ended alike (success, iterations, γ): {len(alike)} of {len(seeds)}"
          + (f"; not: {', '.join(map(str, differ[:20]))}" if differ else ""))
    for name, rows in (("before", a), ("after", b)):
        failed = [s for s in seeds if not rows[s]["success"]]
        print(f"failed {name}: {', '.join(map(str, failed)) or 'none'}")


if __name__ == "__main__":
    main()
