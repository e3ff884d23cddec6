"""The paper's batch evaluation (Table 2): every planner on the same N seeded scenarios.

:func:`run_one` plans one ``(planner, seed)`` pair and returns its row; it is a top-level function
of a module without heavy top-level imports, so it works in ``spawn`` worker processes.
:func:`run_batch` runs all pairs, in-process (``jobs = 1``) or in a process pool whose workers are
single-threaded (``OMP_NUM_THREADS`` etc. = 1 in their environment before NumPy is imported).
A run that raises is recorded as failed with the exception text; the batch goes on.
With a ``journal`` file every finished row is appended to it at once (one JSON line, flushed), and
runs already in it are not run again: a killed batch resumes where it stopped.

The aggregation is pure: :func:`summarize` (rows → one :class:`PlannerSummary` per planner),
:func:`pair_ratios` (summaries → ratios between planners of the same batch) and
:func:`table_markdown` (→ the Markdown tables). Rows are plain dicts with the keys of
:data:`COLUMNS`; :func:`parse_row` turns a row read back from ``runs.csv`` into such a dict.

Units: CPU and wall times in seconds, path lengths in metres, success rates in percent.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

COLUMNS = ("planner", "seed", "success", "planning_time_s", "wall_time_s", "gamma_avg",
           "path_length", "nodes", "collision_checks", "iterations", "waypoints", "duration_s",
           "message")
INT_COLUMNS = ("seed", "nodes", "collision_checks", "iterations", "waypoints")
FLOAT_COLUMNS = ("planning_time_s", "wall_time_s", "gamma_avg", "path_length", "duration_s")

NAN = float("nan")


@dataclass(frozen=True)
class RunSpec:
    """One run of the batch: ``planner`` on the paper scenario of ``seed``."""

    planner: str
    seed: int  # scenario seed, also the planner's RNG seed
    time_limit: float  # planner budget [s]
    preset: str = "paper"


# -- running ------------------------------------------------------------------------------

def single_thread_env() -> None:
    """Pool initializer: one BLAS/OpenMP thread per worker (effective before NumPy's import)."""
    for name in THREAD_VARS:
        os.environ[name] = "1"


@contextlib.contextmanager
def single_threaded_children() -> Iterator[None]:
    """Set :data:`THREAD_VARS` to 1 in this process's environment while the block runs, so that
    worker processes started in it inherit them before they import NumPy; restored after."""
    saved = {name: os.environ.get(name) for name in THREAD_VARS}
    single_thread_env()
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def _one_line(text: str) -> str:
    """``text`` with its line breaks replaced by spaces (one CSV cell, one log line)."""
    return " ".join(str(text).split())


def failed_row(spec: RunSpec, message: str) -> dict[str, Any]:
    """The row of a run that produced no plan at all (it raised, or its worker died)."""
    row: dict[str, Any] = dict.fromkeys(COLUMNS)
    row.update({"planner": spec.planner, "seed": spec.seed, "success": False,
                "message": _one_line(message)})
    for key in FLOAT_COLUMNS:
        row[key] = NAN
    return row


def plan_row(spec: RunSpec, plan: Any, cpu_s: float, wall_s: float) -> dict[str, Any]:
    """The row of a finished run: ``plan`` (a :class:`mcdpr_gym.plan.Plan`), its CPU and wall
    time [s]. Path length [m] and duration [s] are NaN when the plan has no waypoints /
    trajectory."""
    n_way = len(plan.waypoints["t"])
    stats = plan.stats
    return {
        "planner": spec.planner, "seed": spec.seed, "success": bool(plan.success),
        "planning_time_s": cpu_s, "wall_time_s": wall_s, "gamma_avg": plan.gamma_avg,
        "path_length": plan.path_length if n_way else NAN,
        "nodes": stats.get("nodes"), "collision_checks": stats.get("collision_checks"),
        "iterations": stats.get("iterations"), "waypoints": n_way,
        "duration_s": plan.duration if len(plan.trajectory["t"]) else NAN,
        "message": _one_line(plan.message),
    }


def run_one(spec: RunSpec) -> dict[str, Any]:
    """Plan one run and return its row; CPU time (``time.process_time``) and wall time
    (``time.perf_counter``) [s] are measured around ``plan_scenario`` only. Never raises for a
    failing run: the exception's text goes into ``message``."""
    try:
        from mcdpr_gym.scenario import scenario_from_seed
        from planners.collaborative import plan_scenario

        scenario = scenario_from_seed(spec.seed, spec.preset)
        cpu0, wall0 = time.process_time(), time.perf_counter()
        plan = plan_scenario(scenario, spec.planner, seed=spec.seed, time_limit=spec.time_limit)
        cpu_s, wall_s = time.process_time() - cpu0, time.perf_counter() - wall0
    except Exception as exc:
        return failed_row(spec, f"{type(exc).__name__}: {exc}")
    return plan_row(spec, plan, cpu_s, wall_s)


class _TextProgress:
    """Fallback progress report on stderr when tqdm is not installed: one line per run."""

    def __init__(self, total: int) -> None:
        self.total, self.n = total, 0

    def update(self, k: int = 1) -> None:
        self.n += k
        print(f"batch: {self.n}/{self.total} runs", file=sys.stderr, flush=True)

    def close(self) -> None:
        """Nothing to release."""


def progress_bar(total: int) -> Any:
    """A tqdm bar on stderr (or a plain-text fallback) counting ``total`` runs."""
    try:
        from tqdm import tqdm
    except ModuleNotFoundError:
        return _TextProgress(total)
    return tqdm(total=total, file=sys.stderr, unit="run", desc="batch", dynamic_ncols=True)


def _run_pool(specs: Sequence[RunSpec], jobs: int,
              done: Callable[[RunSpec, dict[str, Any]], None]) -> None:
    """Run ``specs`` in a ``spawn`` process pool of ``jobs`` single-threaded workers, handing
    each row to ``done`` as it finishes."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with single_threaded_children():
        pool = ProcessPoolExecutor(max_workers=min(jobs, len(specs)),
                                   mp_context=multiprocessing.get_context("spawn"),
                                   initializer=single_thread_env)
        try:
            futures = {pool.submit(run_one, spec): spec for spec in specs}
            for fut in as_completed(futures):
                spec = futures[fut]
                try:
                    row = fut.result()
                except Exception as exc:  # the worker died, or the row did not come back
                    row = failed_row(spec, f"{type(exc).__name__}: {exc}")
                done(spec, row)
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown()


class Journal:
    """Finished rows of a batch, one JSON line each (``{"spec": …, "row": …}``), appended and
    flushed as they come; a truncated last line (a killed run) is ignored on reading."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = os.fspath(path)
        self.rows: dict[RunSpec, dict[str, Any]] = {}
        if os.path.exists(self.path):
            with open(self.path, encoding="utf-8") as fh:
                for line in fh:
                    try:
                        doc = json.loads(line)
                        self.rows[RunSpec(**doc["spec"])] = doc["row"]
                    except (ValueError, KeyError, TypeError):
                        continue

    def typed_rows(self) -> list[dict[str, Any]]:
        """The recorded rows with NaN back in the float columns (JSON has no NaN)."""
        return [_from_journal(r) for r in self.rows.values()]

    def add(self, spec: RunSpec, row: dict[str, Any]) -> None:
        self.rows[spec] = row
        doc = {"spec": spec.__dict__, "row": {k: _json_value(v) for k, v in row.items()}}
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.write(json.dumps(doc, allow_nan=False) + "\n")
            fh.flush()
            os.fsync(fh.fileno())


def _json_value(value: Any) -> Any:
    return None if isinstance(value, float) and not math.isfinite(value) else value


def _from_journal(row: dict[str, Any]) -> dict[str, Any]:
    return {k: (NAN if v is None and k in FLOAT_COLUMNS else v) for k, v in row.items()}


def run_batch(specs: Sequence[RunSpec], jobs: int = 1,
              progress: Callable[[int], Any] | None = progress_bar,
              journal: str | os.PathLike[str] | None = None) -> list[dict[str, Any]]:
    """Rows of all ``specs``, in the order of ``specs`` whatever ``jobs`` (≥ 1; 1 = in-process).

    ``progress(total)`` makes an object with ``update(k)`` and ``close()``; ``None`` for none.
    ``journal``: a file that records every finished row at once; specs already in it are not
    run again (their recorded rows are returned).
    """
    if jobs < 1:
        raise ValueError(f"jobs = {jobs!r}: expected an integer ≥ 1")
    book = Journal(journal) if journal is not None else None
    done_rows = {s: _from_journal(book.rows[s]) for s in specs if book and s in book.rows}
    todo = [s for s in specs if s not in done_rows]
    bar = progress(len(todo)) if progress else None

    def done(spec: RunSpec, row: dict[str, Any]) -> None:
        done_rows[spec] = row
        if book is not None:
            book.add(spec, row)
        if bar is not None:
            bar.update(1)

    try:
        if jobs == 1 or len(todo) <= 1:
            for spec in todo:
                done(spec, run_one(spec))
        else:
            _run_pool(todo, jobs, done)
    finally:
        if bar is not None:
            bar.close()
    return [done_rows[s] for s in specs]


# -- rows and files -----------------------------------------------------------------------

def _cell(value: Any) -> str:
    """CSV text of one value: booleans ``true``/``false``, NaN and None empty, floats ``%.6g``."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return "" if not math.isfinite(value) else f"{value:.6g}"
    return str(value)


def rows_to_csv(rows: Iterable[dict[str, Any]]) -> str:
    """The ``runs.csv`` text: a header of :data:`COLUMNS`, then one line per row."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS)
    for row in rows:
        writer.writerow([_cell(row.get(key)) for key in COLUMNS])
    return buf.getvalue()


def parse_row(raw: dict[str, str]) -> dict[str, Any]:
    """A row read from ``runs.csv`` (all strings) with its types back: empty cells become NaN
    (floats) or None (integers)."""
    row: dict[str, Any] = dict(raw)
    row["success"] = str(raw.get("success", "")).strip().lower() in ("true", "1", "yes")
    for key in FLOAT_COLUMNS:
        text = str(raw.get(key) or "").strip()
        row[key] = float(text) if text else NAN
    for key in INT_COLUMNS:
        text = str(raw.get(key) or "").strip()
        row[key] = int(float(text)) if text else None
    row["message"] = raw.get("message") or ""
    return row


def read_runs_csv(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The typed rows of a ``runs.csv`` file."""
    with open(path, newline="", encoding="utf-8") as fh:
        return [parse_row(raw) for raw in csv.DictReader(fh)]


# -- aggregation (pure) -------------------------------------------------------------------

@dataclass(frozen=True)
class PlannerSummary:
    """One planner's line of Table 2. Times are CPU times over every run that returned a plan
    (failed searches count with the time they used); γ and path length over successful runs;
    nodes and collision checks over every run that reported them. NaN where no run counts."""

    planner: str
    runs: int
    successes: int
    time_mean: float  # CPU time per run, mean [s]
    time_median: float  # CPU time per run, median [s]
    gamma_avg: float  # mean over successful runs of the run's average γ [-]
    path_length: float  # mean over successful runs [m]
    nodes: float  # mean tree size [-]
    collision_checks: float  # mean number of checks [-]

    @property
    def success_rate(self) -> float:
        """Successful runs over all runs [%] (NaN without runs)."""
        return 100.0 * self.successes / self.runs if self.runs else NAN


@dataclass(frozen=True)
class PairRatio:
    """Ratios ``a / b`` of two planners of the same batch [-] (NaN where undefined)."""

    a: str
    b: str
    time_mean: float
    time_median: float
    gamma: float


def _finite(values: Iterable[Any]) -> list[float]:
    """The finite numbers among ``values`` (None and NaN dropped)."""
    out = []
    for v in values:
        if v is None or isinstance(v, bool):
            continue
        v = float(v)
        if math.isfinite(v):
            out.append(v)
    return out


def mean(values: Iterable[Any]) -> float:
    """Mean of the finite values, NaN if there are none."""
    vals = _finite(values)
    return statistics.fmean(vals) if vals else NAN


def median(values: Iterable[Any]) -> float:
    """Median of the finite values, NaN if there are none."""
    vals = _finite(values)
    return float(statistics.median(vals)) if vals else NAN


def summarize_planner(planner: str, rows: Sequence[dict[str, Any]]) -> PlannerSummary:
    """The :class:`PlannerSummary` of ``rows`` (all of one planner)."""
    ok = [r for r in rows if r.get("success")]
    times = [r.get("planning_time_s") for r in rows]
    return PlannerSummary(
        planner=planner, runs=len(rows), successes=len(ok),
        time_mean=mean(times), time_median=median(times),
        gamma_avg=mean(r.get("gamma_avg") for r in ok),
        path_length=mean(r.get("path_length") for r in ok),
        nodes=mean(r.get("nodes") for r in rows),
        collision_checks=mean(r.get("collision_checks") for r in rows))


def summarize(rows: Iterable[dict[str, Any]],
              planners: Sequence[str] | None = None) -> list[PlannerSummary]:
    """One summary per planner, in the order of ``planners`` (default: first appearance)."""
    rows = list(rows)
    order = list(planners) if planners is not None else list(dict.fromkeys(
        r["planner"] for r in rows))
    return [summarize_planner(p, [r for r in rows if r["planner"] == p]) for p in order]


def _ratio(a: float, b: float) -> float:
    """``a / b``, NaN when either is NaN or ``b`` is 0."""
    if not (math.isfinite(a) and math.isfinite(b)) or b == 0:
        return NAN
    return a / b


def pair_ratios(summaries: Sequence[PlannerSummary]) -> list[PairRatio]:
    """For every pair ``a`` before ``b`` in ``summaries``: ratios of mean and median CPU time
    and of average γ."""
    out = []
    for i, a in enumerate(summaries):
        for b in summaries[i + 1:]:
            out.append(PairRatio(a.planner, b.planner, _ratio(a.time_mean, b.time_mean),
                                 _ratio(a.time_median, b.time_median),
                                 _ratio(a.gamma_avg, b.gamma_avg)))
    return out


def _num(value: float, fmt: str) -> str:
    """``value`` formatted with ``fmt``, ``n/a`` when NaN."""
    return format(value, fmt) if math.isfinite(value) else "n/a"


def machine_line(runs: int, time_limit: float, first_seed: int = 0, jobs: int = 1) -> str:
    """The line under the tables: processor, CPU count, N, seeds, time limit [s] and jobs."""
    cpu = platform.processor() or platform.machine() or "unknown processor"
    return (f"Machine: {cpu}, {os.cpu_count()} CPUs (os.cpu_count()). N = {runs} scenarios per "
            f"planner (seeds {first_seed}–{first_seed + runs - 1}), time limit {time_limit:g} s, "
            f"{jobs} job(s), each run single-threaded; CPU time from time.process_time().")


def table_markdown(summaries: Sequence[PlannerSummary], ratios: Sequence[PairRatio],
                   footer: str = "") -> str:
    """Table 2 as Markdown (one row per planner), the table of ratios, then ``footer``."""
    lines = ["| Planner | CPU time mean [s] | CPU time median [s] | Success rate [%] | "
             "Average γ | Path length mean [m] | Nodes mean | Collision checks mean |",
             "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for s in summaries:
        lines.append(f"| {s.planner} | {_num(s.time_mean, '.3f')} | {_num(s.time_median, '.3f')} "
                     f"| {_num(s.success_rate, '.1f')} | {_num(s.gamma_avg, '.3f')} "
                     f"| {_num(s.path_length, '.2f')} | {_num(s.nodes, '.1f')} "
                     f"| {_num(s.collision_checks, '.0f')} |")
    lines.append("")
    lines.append("CPU time over all runs; γ and path length over successful runs only; nodes "
                 "and collision checks over all runs.")
    if ratios:
        lines += ["", "| Ratio | CPU time mean ratio | CPU time median ratio | γ ratio |",
                  "|---|---:|---:|---:|"]
        for r in ratios:
            lines.append(f"| {r.a} / {r.b} | {_num(r.time_mean, '.3f')} "
                         f"| {_num(r.time_median, '.3f')} | {_num(r.gamma, '.3f')} |")
    if footer:
        lines += ["", footer]
    return "\n".join(lines) + "\n"
