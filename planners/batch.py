"""The paper's batch evaluation (Table 2): every planner on the same N seeded scenarios.

:func:`run_one` plans one ``(planner, seed)`` pair and returns its row; it is a top-level function
of a module without heavy top-level imports, so it works in ``spawn`` worker processes.
:func:`run_batch` runs all pairs on the execution layer (:mod:`mcdpr_gym.execution`): in-process,
in a local pool of single-threaded processes, or as Ray tasks. A run that raises is recorded as
failed with the exception text; the batch goes on. With a ``journal`` file every finished row is
appended to it at once (one JSON line, fsync-ed), and runs already in it are not run again: a
killed batch resumes where it stopped. Every run's seed is its scenario's seed, so rows do not
depend on the backend or the number of workers (planning times aside).

The aggregation is pure: :func:`summarize` (rows → one :class:`PlannerSummary` per planner),
:func:`pair_ratios` (summaries → ratios between planners of the same batch),
:func:`common_success_ratios` (rows → ratios over the scenarios two planners both solved) and
:func:`table_markdown` (→ the Markdown tables). Rows are plain dicts with the keys of
:data:`COLUMNS`; :func:`parse_row` turns a row read back from ``runs.csv`` into such a dict.

Units: CPU and wall times in seconds, path lengths in metres, success rates in percent.
"""

from __future__ import annotations

import csv
import io
import math
import os
import platform
import statistics
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

from mcdpr_gym.execution import Journal, one_line, run_journaled

COLUMNS = ("planner", "seed", "success", "planning_time_s", "wall_time_s", "gamma_avg",
           "path_length", "nodes", "collision_checks", "iterations", "max_iterations",
           "restarts", "waypoints", "duration_s", "message")
INT_COLUMNS = ("seed", "nodes", "collision_checks", "iterations", "max_iterations", "restarts",
               "waypoints")
FLOAT_COLUMNS = ("planning_time_s", "wall_time_s", "gamma_avg", "path_length", "duration_s")

NAN = float("nan")


# RunSpec fields a journal key leaves out when unset (as before they existed)
OPTIONAL_KEYS = ("max_iterations", "tip_margin", "clearance", "restart_after")


@dataclass(frozen=True)
class RunSpec:
    """One run of the batch: ``planner`` on the paper scenario of ``seed``."""

    planner: str
    seed: int  # scenario seed, also the planner's RNG seed
    time_limit: float  # planner budget [s]
    preset: str = "paper"
    max_iterations: int | None = None  # work budget: RRT iterations (None: the time limit only)
    tip_margin: float | None = None  # planning margin [N·m] (None: the preset's)
    clearance: float | None = None  # planning clearance of the bases [m] (None: the preset's)
    restart_after: int | None = None  # iterations without a vertex before a new tree (None: the
    # preset's PlannerConfig.restart_after)

    def __post_init__(self) -> None:  # one journal key for 10 and 10.0
        object.__setattr__(self, "seed", int(self.seed))
        object.__setattr__(self, "time_limit", float(self.time_limit))
        for name in ("max_iterations", "restart_after"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, int(getattr(self, name)))
        for name in ("tip_margin", "clearance"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, float(getattr(self, name)))

    def key(self) -> dict[str, Any]:
        """The run's identity in a journal (without the unset options, as before they
        existed)."""
        return {k: v for k, v in self.__dict__.items()
                if not (k in OPTIONAL_KEYS and v is None)}


# -- running ------------------------------------------------------------------------------

def failed_row(spec: RunSpec, message: str) -> dict[str, Any]:
    """The row of a run that produced no plan at all (it raised, or its worker died)."""
    row: dict[str, Any] = dict.fromkeys(COLUMNS)
    row.update({"planner": spec.planner, "seed": spec.seed, "success": False,
                "max_iterations": spec.max_iterations, "message": one_line(message)})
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
        "iterations": stats.get("iterations"), "max_iterations": stats.get("max_iterations"),
        "restarts": stats.get("restarts"), "waypoints": n_way,
        "duration_s": plan.duration if len(plan.trajectory["t"]) else NAN,
        "message": one_line(plan.message),
    }


def run_one(spec: RunSpec) -> dict[str, Any]:
    """Plan one run and return its row; CPU time (``time.process_time``) and wall time
    (``time.perf_counter``) [s] are measured around ``plan_scenario`` only. Never raises for a
    failing run: the exception's text goes into ``message``."""
    try:
        from mcdpr_gym.scenario import scenario_from_seed
        from planners.collaborative import PlanOptions, plan_scenario
        from planners.registry import prepare_planner

        scenario = scenario_from_seed(spec.seed, spec.preset)
        prepare_planner(spec.planner)  # not in the run's CPU time
        options = PlanOptions(tip_margin=spec.tip_margin, clearance=spec.clearance,
                              restart_after=spec.restart_after)
        cpu0, wall0 = time.process_time(), time.perf_counter()
        plan = plan_scenario(scenario, spec.planner, seed=spec.seed, time_limit=spec.time_limit,
                             max_iterations=spec.max_iterations, options=options)
        cpu_s, wall_s = time.process_time() - cpu0, time.perf_counter() - wall0
    except Exception as exc:
        return failed_row(spec, f"{type(exc).__name__}: {exc}")
    return plan_row(spec, plan, cpu_s, wall_s)


def run_batch(specs: Sequence[RunSpec], jobs: int | None = 1, progress: bool = True,
              journal: str | os.PathLike[str] | None = None, **execution: Any
              ) -> list[dict[str, Any]]:
    """Rows of all ``specs``, in the order of ``specs`` whatever the backend and ``jobs`` (≥ 1;
    1 = in-process on the local backend, None = every CPU available).

    ``progress``: a progress bar on stderr. ``journal``: a file that records every finished row
    at once; specs already in it are not run again (their recorded rows are returned).
    ``execution``: ``backend``, ``ray_address``, ``chunk_size`` of
    :func:`mcdpr_gym.execution.run_tasks`.
    """
    rows = run_journaled(run_one, list(specs), [s.key() for s in specs],
                         lambda i, msg: failed_row(specs[i], msg), journal=journal,
                         desc="batch", unit="run", progress=progress, jobs=jobs, **execution)
    return [from_journal(r) for r in rows]


def read_journal(path: str | os.PathLike[str]) -> list[dict[str, Any]]:
    """The typed rows recorded in a batch's ``runs.jsonl`` (NaN back in the float columns)."""
    return [from_journal(r) for r in Journal(path).rows.values()]


def from_journal(row: dict[str, Any]) -> dict[str, Any]:
    """A row as recorded in a journal (NaN stored as null) with NaN back in the float columns."""
    return {k: (NAN if v is None and k in FLOAT_COLUMNS else v) for k, v in row.items()}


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
    """The typed rows of a ``runs.csv`` file (at most :data:`mcdpr_gym.io.MAX_JSON_BYTES`);
    ``ValueError`` naming the file when it cannot be read or a cell is not of its column's
    type (a number, an integer)."""
    from mcdpr_gym.io import read_text

    text = read_text(path)
    try:
        return [parse_row(raw) for raw in csv.DictReader(io.StringIO(text, newline=""))]
    except (ValueError, OverflowError, csv.Error) as exc:
        raise ValueError(f"{path}: not a runs.csv of mcdpr batch ({exc})") from None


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


@dataclass(frozen=True)
class CommonRatio:
    """Ratios ``a / b`` over the scenarios (seeds) that both planners solved [-]: a fairer
    comparison of time, γ and path length when one planner fails often (its failures cost the
    whole budget, and its successes are the easy scenarios)."""

    a: str
    b: str
    scenarios: int  # seeds solved by both
    time_mean: float
    gamma: float
    path_length: float


def common_success_ratios(rows: Iterable[dict[str, Any]], first: str,
                          others: Sequence[str]) -> list[CommonRatio]:
    """``first`` against each of ``others`` on the seeds both solved (NaN where there are none)."""
    solved: dict[str, dict[int, dict[str, Any]]] = {}
    for r in rows:
        if r.get("success"):
            solved.setdefault(r["planner"], {})[r["seed"]] = r
    mine = solved.get(first, {})
    out = []
    for other in others:
        theirs = solved.get(other, {})
        seeds = sorted(set(mine) & set(theirs))

        def ratio(key: str, seeds: list[int] = seeds, theirs: dict = theirs) -> float:
            return _ratio(mean(mine[s][key] for s in seeds), mean(theirs[s][key] for s in seeds))

        out.append(CommonRatio(first, other, len(seeds), ratio("planning_time_s"),
                               ratio("gamma_avg"), ratio("path_length")))
    return out


def _num(value: float, fmt: str) -> str:
    """``value`` formatted with ``fmt``, ``n/a`` when NaN."""
    return format(value, fmt) if math.isfinite(value) else "n/a"


def machine_line(runs: int, time_limit: float, first_seed: int = 0,
                 workers: str = "1 worker") -> str:
    """The line under the tables: processor, CPU count, N, seeds, time limit [s], workers."""
    cpu = platform.processor() or platform.machine() or "unknown processor"
    return (f"Machine: {cpu}, {os.cpu_count()} CPUs (os.cpu_count()). N = {runs} scenarios per "
            f"planner (seeds {first_seed}–{first_seed + runs - 1}), time limit {time_limit:g} s, "
            f"{workers}; CPU time from time.process_time() (every thread of the run).")


def settings_line(preset: str, max_iterations: int | None, tip_margin: float | None,
                  clearance: float | None, restart_after: int | None) -> str:
    """The batch's planning settings, for the line under the tables (what two batches with
    different flags would otherwise hide): the preset, the work budget, and the overrides of
    the preset's margins and restarts."""
    parts = [f"preset {preset}",
             "no work budget" if max_iterations is None else
             f"work budget {max_iterations} iterations"]
    for name, value, unit in (("tip margin", tip_margin, " N·m"), ("clearance", clearance, " m"),
                              ("restart after", restart_after, " iterations")):
        if value is not None:
            parts.append(f"{name} {value if isinstance(value, int) else format(value, 'g')}{unit}")
    return " Settings: " + ", ".join(parts) + " (else the preset's)."


def table_markdown(summaries: Sequence[PlannerSummary], ratios: Sequence[PairRatio],
                   footer: str = "", common: Sequence[CommonRatio] = ()) -> str:
    """Table 2 as Markdown (one row per planner), the table of ratios, the ratios over the
    scenarios both planners solved (``common``), then ``footer``."""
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
    if common:
        lines += ["", "On the scenarios both planners solved:", "",
                  "| Ratio | Scenarios | CPU time mean ratio | γ ratio | Path length ratio |",
                  "|---|---:|---:|---:|---:|"]
        for c in common:
            lines.append(f"| {c.a} / {c.b} | {c.scenarios} | {_num(c.time_mean, '.3f')} "
                         f"| {_num(c.gamma, '.3f')} | {_num(c.path_length, '.3f')} |")
    if footer:
        lines += ["", footer]
    return "\n".join(lines) + "\n"
