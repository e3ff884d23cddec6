"""Execution-layer measurements (docs/scaling.md): per-task overhead of the local pool and of Ray,
and the speed-up of ``mcdpr batch`` with 2 workers over 1 on both backends.

    python scripts/bench_execution.py --runs 200 --time-limit 1 --out /tmp/bench-exec

Overhead: no-op tasks (``abs``), one per worker job (chunk size 1): the time per task is what
the layer itself costs (submission, pickling, the result's return), as the slope between runs of
``--tasks`` / 10 and ``--tasks`` tasks, so startup does not count in it (it is measured
separately: the local pool's spawn and imports; ``ray.init`` and the first tasks).

Speed-up: the same ``mcdpr batch`` command (the adaptive planner on ``--runs`` paper scenarios)
with ``--jobs 1`` and ``--jobs 2`` per backend, wall-clock time of the whole command, process
start and Ray start included. The planner stops on
a wall-clock budget, so a speed-up alone could hide two workers sharing one core; the mean
planning CPU time per run shows whether each worker had a core of its own (it stays at about the
budget if so, and halves if not). Run it on an otherwise idle machine.
"""

from __future__ import annotations

import csv
import statistics
import subprocess
import sys
import time
from pathlib import Path

from mcdpr_gym.cli import float_in, int_at_least, script_parser
from mcdpr_gym.execution import ray_init_kwargs, run_tasks
from mcdpr_gym.io import check_writable_dir


def _timed(backend: str, jobs: int, n: int) -> float:
    """Wall time [s] of ``n`` no-op tasks, one per worker job."""
    t0 = time.perf_counter()
    out = dict(run_tasks(abs, list(range(-n, 0)), backend, jobs=jobs, chunk_size=1))
    assert len(out) == n and out[0] == n
    return time.perf_counter() - t0


def overhead(backend: str, jobs: int, tasks: int, repeats: int) -> tuple[float, float]:
    """(startup [s], time per no-op task [ms]) of ``backend`` with ``jobs`` workers. The time
    per task is the slope between runs of ``tasks // 10`` and ``tasks`` tasks (medians over
    ``repeats``), so the start of a pool (spawn, imports) does not count in it. Startup: a
    local pool's first ``jobs`` tasks; ``ray.init`` and Ray's first ``jobs`` tasks."""
    if backend == "ray":
        import ray

        t0 = time.perf_counter()
        ray.init(**ray_init_kwargs(jobs))
        _timed("ray", jobs, jobs)
        startup = time.perf_counter() - t0
    else:
        startup = _timed("local", jobs, jobs)
    small, big = max(1, tasks // 10), tasks
    t_small = statistics.median(_timed(backend, jobs, small) for _ in range(repeats))
    t_big = statistics.median(_timed(backend, jobs, big) for _ in range(repeats))
    if backend == "ray":
        ray.shutdown()
    return startup, (t_big - t_small) / (big - small) * 1e3


def batch(backend: str, jobs: int, runs: int, time_limit: float, out: Path
          ) -> tuple[float, int, float]:
    """(wall time [s], successes, mean planning CPU time per run [s]) of one ``mcdpr batch``
    command."""
    folder = out / f"{backend}-{jobs}"
    cmd = [sys.executable, "-m", "mcdpr_gym.cli", "batch", "--runs", str(runs), "--planners",
           "adaptive-rrt", "--time-limit", str(time_limit), "--backend", backend, "--jobs",
           str(jobs), "--out", str(folder)]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    with open(folder / "runs.csv", newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    ok = sum(r["success"] == "true" for r in rows)
    cpu = statistics.fmean(float(r["planning_time_s"] or "nan") for r in rows)
    return wall, ok, cpu


def main() -> None:
    ap = script_parser(__doc__)
    count = int_at_least(1)
    ap.add_argument("--runs", type=count, default=200, help="scenarios of the batch")
    ap.add_argument("--time-limit", type=float_in(0.0, lo_open=True), default=1.0,
                    help="planning budget per run [s]")
    ap.add_argument("--tasks", type=count, default=2000, help="no-op tasks per overhead sample")
    ap.add_argument("--repeats", type=count, default=3, help="overhead samples (median)")
    ap.add_argument("--out", type=Path, required=True, help="folder for the batches' output")
    ap.add_argument("--skip-batch", action="store_true", help="overheads only")
    args = ap.parse_args()
    if not args.skip_batch:
        try:
            check_writable_dir(args.out, "--out")
        except ValueError as exc:
            ap.error(str(exc))
    print("| Backend | Workers | Startup [s] | Per no-op task [ms] |\n|---|---:|---:|---:|")
    for backend, jobs in (("local", 2), ("ray", 2)):
        start, per = overhead(backend, jobs, args.tasks, args.repeats)
        print(f"| {backend} | {jobs} | {start:.2f} | {per:.3f} |", flush=True)
    if args.skip_batch:
        return
    print(f"\n`mcdpr batch --runs {args.runs} --planners adaptive-rrt --time-limit "
          f"{args.time_limit:g}`\n")
    print("| Backend | Workers | Wall time [s] | Successes | Planning CPU per run [s] | Speed-up |"
          "\n|---|---:|---:|---:|---:|---:|")
    for backend in ("local", "ray"):
        base = None
        for jobs in (1, 2):
            wall, ok, cpu = batch(backend, jobs, args.runs, args.time_limit, args.out)
            base = base or wall
            print(f"| {backend} | {jobs} | {wall:.1f} | {ok}/{args.runs} | {cpu:.3f} "
                  f"| {base / wall:.2f} |", flush=True)


if __name__ == "__main__":
    main()
