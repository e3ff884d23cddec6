"""Plan a batch of scenarios and replay every successful plan in PyBullet: how many reach the goal,
how closely the robot tracks them, and why the others fail.

Each scenario seed is planned as ``mcdpr batch`` plans it (``plan_scenario(scenario_from_seed(s),
planner, seed=s, time_limit)``); the plan file goes to ``WORK/plans/SEED.json`` and is replayed
with ``mcdpr replay``'s tracker (``planners.replay.replay_plan``). The rows go to
``WORK/runs.jsonl`` as they finish (run again to resume) and ``WORK/replays.csv``; the summary
(success of planning and of the replays, the share within the paper's tracking errors, the
failure causes of :func:`planners.replay.failure_cause`) is printed and written to
``WORK/summary.md``.

    python scripts/replay_batch.py --seeds 21000-21199 --work runs/replay200 --jobs 2
"""

from __future__ import annotations

import csv
import io
import os
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mcdpr_gym.cli import float_in, int_at_least, script_parser
from mcdpr_gym.config import PRESETS
from mcdpr_gym.execution import run_journaled
from mcdpr_gym.io import check_writable_dir, write_text_atomic
from planners.cli import seeds_of_flag
from planners.registry import PLANNERS

PAPER_BASE_CM, PAPER_EE_CM = 2.8, 4.1  # CoppeliaSim tracking errors of the paper [cm]
COLUMNS = ("seed", "planned", "message", "plan_cpu_s", "duration_s", "gamma_avg",
           "path_length", "end", "cause", "base_max_cm", "ee_max_cm", "replay_wall_s")


@dataclass(frozen=True)
class Task:
    """One scenario: plan it (``planner``, ``time_limit`` [s], ``preset``) and replay it."""

    seed: int
    planner: str
    time_limit: float
    preset: str
    work: str
    tip_margin: float | None = None  # [N·m]; None: the preset's
    clearance: float | None = None  # [m]; None: the preset's
    max_iterations: int | None = None  # work budget of RRT iterations; None: the time limit only


def run(task: Task) -> dict[str, Any]:
    """Plan and replay one scenario; the row of :data:`COLUMNS`."""
    from mcdpr_gym.scenario import scenario_from_seed
    from planners.collaborative import PlanOptions, plan_scenario
    from planners.replay import replay_plan

    scenario = scenario_from_seed(task.seed, task.preset)
    cpu0 = time.process_time()
    options = PlanOptions(tip_margin=task.tip_margin, clearance=task.clearance)
    plan = plan_scenario(scenario, task.planner, seed=task.seed, time_limit=task.time_limit,
                         options=options, max_iterations=task.max_iterations)
    row: dict[str, Any] = {"seed": task.seed, "planned": plan.success, "message": plan.message,
                           "plan_cpu_s": time.process_time() - cpu0}
    plan.write(Path(task.work) / "plans" / f"{task.seed}.json")
    if not plan.success:
        return row
    row.update(duration_s=plan.duration, gamma_avg=plan.gamma_avg, path_length=plan.path_length)
    wall0 = time.perf_counter()
    result = replay_plan(plan, progress=False)
    summary = result.summary()
    row.update(end=result.termination, cause=result.cause,
               base_max_cm=100 * summary["base_max"], ee_max_cm=100 * summary["ee_max"],
               replay_wall_s=time.perf_counter() - wall0)
    return row


def summarise(rows: list[dict[str, Any]]) -> str:
    """The summary table (markdown) of the rows."""
    planned = [r for r in rows if r.get("planned")]
    done = [r for r in planned if r.get("end") == "success"]
    within = [r for r in done if r["base_max_cm"] <= PAPER_BASE_CM
              and r["ee_max_cm"] <= PAPER_EE_CM]
    causes = Counter(f"{r['end']}: {r['cause']}" for r in planned if r.get("end") != "success")

    def share(a: list, b: list) -> str:
        return f"{len(a)}/{len(b)} = {100 * len(a) / len(b):.1f} %" if b else "–"

    def med(key: str, rs: list) -> str:  # over the rows that have it (not a crashed run's)
        vals = [r[key] for r in rs if r.get(key) is not None]
        return f"{np.median(vals):.2f}" if vals else "–"

    lines = [
        "| measure | value |", "|---|---|",
        f"| scenarios | {len(rows)} |",
        f"| planned (success) | {share(planned, rows)} |",
        f"| successful plans that reach the goal in PyBullet | {share(done, planned)} |",
        f"| of those, base ≤ {PAPER_BASE_CM} cm and end-effector ≤ {PAPER_EE_CM} cm | "
        f"{share(within, done)} |",
        f"| median planning CPU time [s] | {med('plan_cpu_s', rows)} |",
        f"| median trajectory duration [s] | {med('duration_s', planned)} |",
        f"| median base / end-effector max tracking error [cm] (reached) | "
        f"{med('base_max_cm', done)} / {med('ee_max_cm', done)} |",
        "", "| failure in PyBullet: cause | runs |", "|---|---:|",
        *[f"| {k} | {v} |" for k, v in causes.most_common()],
    ]
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--seeds", required=True, help="scenario seeds, e.g. 21000-21199 or 1,4,7")
    ap.add_argument("--work", required=True, help="output folder (plans/, runs.jsonl, ...)")
    ap.add_argument("--planner", default="adaptive-rrt", choices=list(PLANNERS),
                    help="the planner")
    ap.add_argument("--time-limit", type=float_in(0.0, lo_open=True), default=10.0,
                    help="planning budget [s]")
    ap.add_argument("--preset", default="paper", choices=list(PRESETS),
                    help="the scenarios' preset")
    ap.add_argument("--tip-margin", type=float_in(0.0, 100.0), default=None, metavar="NM",
                    help="planning tipping margin [N·m] (default: the preset's)")
    ap.add_argument("--clearance", type=float_in(0.0, 0.5), default=None, metavar="M",
                    help="planning clearance of the bases [m] (default: the preset's)")
    ap.add_argument("--max-iterations", type=int_at_least(1), default=None, metavar="N",
                    help="work budget: RRT iterations per plan, besides the time limit (default: "
                    "none); with a generous --time-limit the plans do not depend on the load")
    ap.add_argument("--jobs", type=int_at_least(1), default=1, help="worker processes")
    args = ap.parse_args()
    seeds = seeds_of_flag(args.seeds, "replay_batch")
    if seeds is None:
        ap.exit(2)
    try:
        work = check_writable_dir(args.work, "--work")
        check_writable_dir(work / "plans", "--work")
    except ValueError as exc:
        ap.error(str(exc))
    tasks = [Task(s, args.planner, args.time_limit, args.preset, os.fspath(work),
                  args.tip_margin, args.clearance, args.max_iterations) for s in seeds]
    specs = [{"seed": t.seed, "planner": t.planner, "time_limit": t.time_limit,
              "preset": t.preset, "tip_margin": t.tip_margin, "clearance": t.clearance,
              **({} if t.max_iterations is None else {"max_iterations": t.max_iterations})}
             for t in tasks]
    rows = run_journaled(run, tasks, specs,
                         lambda i, msg: {"seed": tasks[i].seed, "planned": False,
                                         "message": msg},
                         journal=work / "runs.jsonl", desc="plan + replay", unit="scenario",
                         jobs=args.jobs)
    buf = io.StringIO()
    w = csv.DictWriter(buf, COLUMNS, extrasaction="ignore", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    write_text_atomic(work / "replays.csv", buf.getvalue())
    text = summarise(rows)
    write_text_atomic(work / "summary.md", text)
    print(text)


if __name__ == "__main__":
    main()
