"""The planner layer's commands for ``mcdpr`` (found by :mod:`mcdpr_gym.cli`): ``plan``,
``plot`` and ``batch``.

Exit codes: 0 success, 1 no plan found (``plan``; the file is still written), 2 bad input (a
:class:`~mcdpr_gym.cli.UserError`, one line on stderr in :func:`mcdpr_gym.cli.main`: every
``ValueError`` of the checks a command runs in :func:`~mcdpr_gym.cli.user_input` before its
work). The planner, matplotlib
and tqdm are imported inside the command functions, so ``mcdpr --help`` stays fast.
Times in seconds, lengths in metres.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
import time
from pathlib import Path
from typing import Any

from mcdpr_gym.cli import PRESET_HELP, UserError, check_seed, user_input
from mcdpr_gym.config import ATTEMPT_ITERATIONS, MAX_ITERATIONS, MAX_RESTART_AFTER
from mcdpr_gym.envs.render import MAX_EVERY
from mcdpr_gym.io import (
    check_distinct,
    check_folder_name,
    check_output_file,
    check_output_name,
    check_writable_dir,
    write_text_atomic,
)

DEFAULT_PLANNER = "adaptive-rrt"
DEFAULT_TIME_LIMIT = 10.0  # planner budget per plan [s]
MAX_RUNS = 100_000  # scenarios per planner of one batch (its runs are listed before any starts)
MAX_ITERATIONS_HELP = ("work budget: RRT iterations per plan over all its attempts, besides the "
                       "time limit (default: none, the time limit alone, each attempt's search "
                       f"stopping at {ATTEMPT_ITERATIONS}); with a generous --time-limit the "
                       "plan does not depend on the machine's load")


# -- checks of user input -----------------------------------------------------------------

def check_time_limit(value: float) -> float:
    """``value`` [s] if it is a positive finite number; ``UserError`` otherwise."""
    if not (math.isfinite(value) and value > 0):
        raise UserError(f"--time-limit = {value:g}: expected a positive number of seconds")
    return float(value)


def check_max_iterations(value: int | None) -> int | None:
    """``value`` (RRT iterations) if it is None or an integer in [1, ``MAX_ITERATIONS``];
    ``UserError`` otherwise."""
    if value is not None and not 1 <= value <= MAX_ITERATIONS:
        raise UserError(f"--max-iterations = {value}: expected an integer in "
                        f"[1, {MAX_ITERATIONS:.0e}]")
    return value


def check_margin(value: float | None, flag: str, hi: float) -> float | None:
    """``value`` if it is None or a number in [0, hi]; ``UserError`` naming ``flag``."""
    if value is not None and not (math.isfinite(value) and 0.0 <= value <= hi):
        raise UserError(f"{flag} = {value:g}: expected a number in [0, {hi:g}]")
    return value


def add_margin_args(p: argparse.ArgumentParser) -> None:
    """``--tip-margin`` and ``--clearance`` (docs/planner.md, "Robust margins"), and
    ``--restart-after`` ("Restarts")."""
    p.add_argument("--tip-margin", type=float, default=None, metavar="NM",
                   help="keep every base this far from tipping [N·m] (default: the preset's, "
                   "paper 17, paper-exact 0)")
    p.add_argument("--clearance", type=float, default=None, metavar="M",
                   help="plan the bases this much beyond eq. 2 and 3 [m] (default: the "
                   "preset's, paper 0.03, paper-exact 0)")
    p.add_argument("--restart-after", type=int, default=None, metavar="N",
                   help="give up a base-search tree that adds no vertex in N iterations and "
                   "start a new one; 0: one tree, the paper's (default: the preset's, paper "
                   "10000, paper-exact 0). For the RRTs of adaptive-rrt, goal-bias-rrt and "
                   "direct-transcription's first guess; the other planners search their own "
                   "way and ignore it")


def check_margin_args(args: argparse.Namespace) -> tuple[float | None, float | None]:
    """The validated ``--tip-margin`` [N·m] and ``--clearance`` [m] (and ``--restart-after``,
    checked only)."""
    after = args.restart_after
    if after is not None and not 0 <= after <= MAX_RESTART_AFTER:
        raise UserError(f"--restart-after = {after}: expected an integer number of iterations "
                        f"in [0, {MAX_RESTART_AFTER}] (0: no restarts)")
    return (check_margin(args.tip_margin, "--tip-margin", 100.0),
            check_margin(args.clearance, "--clearance", 0.5))


def parse_seeds(text: str) -> list[int]:
    """Scenario seeds of a script's flag: ``"0-9"`` (inclusive) or ``"1,4,7"``; ``ValueError``
    saying what was expected for anything else, an empty range (``"9-3"``) included."""
    expected = "expected A-B with 0 <= A <= B (e.g. 0-9) or a list like 1,4,7"
    lo, dash, hi = text.strip().partition("-")
    try:
        seeds = (list(range(int(lo), int(hi) + 1)) if dash
                 else [int(s) for s in text.split(",")])
    except ValueError:
        raise ValueError(f"{text!r}: {expected}") from None
    if not seeds or min(seeds) < 0:
        raise ValueError(f"{text!r}: {expected}")
    return seeds


def seeds_of_flag(text: str, prog: str, flag: str = "--seeds") -> list[int] | None:
    """:func:`parse_seeds` for a script's ``flag``: the seeds, or None after one line on stderr,
    ``"<prog>: error: <flag> <text>: <what was expected>"`` (the script then exits with 2)."""
    try:
        return parse_seeds(text)
    except ValueError as exc:
        print(f"{prog}: error: {flag} {text}: {exc}", file=sys.stderr)
        return None


def known_planners() -> dict[str, Any]:
    """The planner registry of :mod:`planners.registry` (name → spec)."""
    from planners.registry import PLANNERS

    return PLANNERS


def check_planner_extra(name: str) -> None:
    """``UserError`` naming the extra when planner ``name`` needs a package that is not
    installed (OMPL, CasADi): refused before any run, rather than failing every run."""
    requires = known_planners()[name].requires
    if requires is not None:
        with user_input():
            requires()


def check_planner(name: str, known: dict[str, Any]) -> str:
    """``name`` if it is a known planner; ``UserError`` listing the known names otherwise."""
    if name not in known:
        raise UserError(f"planner {name!r}: unknown; expected one of {', '.join(known)}")
    return name


def planner_descriptions() -> dict[str, str]:
    """One line per planner name."""
    return {name: spec.description for name, spec in known_planners().items()}


def _fmt(value: Any, fmt: str, unit: str = "") -> str:
    """``value`` formatted (``n/a`` for None or NaN), with its unit."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:{fmt}}" + (f" {unit}" if unit else "")


# -- mcdpr plan ---------------------------------------------------------------------------

def _problem(args: argparse.Namespace) -> Any:  # in user_input
    """The scenario to plan: the file of ``--scenario`` (validated) or the seed's scenario."""
    from mcdpr_gym.scenario import load_scenario, scenario_from_seed

    if args.scenario is None:
        return scenario_from_seed(args.seed, args.preset or "paper")
    scn = load_scenario(args.scenario)
    if args.preset is not None and args.preset != scn.preset:
        raise UserError(f"{args.scenario}: the scenario uses preset {scn.preset!r}, "
                         f"not --preset {args.preset!r}")
    return scn


def _search_line(stats: dict[str, Any]) -> str:
    """``"5236 iterations, 1 attempt, 0 restarts"`` from a plan's ``stats`` ("n/a" without
    the counts: a baseline planner's plan may not give them)."""
    if not all(isinstance(stats.get(k), int) for k in ("iterations", "attempts")):
        return "n/a"

    def count(n: int, word: str) -> str:
        return f"{n} {word}{'' if n == 1 else 's'}"

    return ", ".join([count(stats["iterations"], "iteration"), count(stats["attempts"], "attempt"),
                      count(int(stats.get("restarts", 0)), "restart")])


def plan_summary(plan: Any, wall_s: float, out: str) -> list[str]:
    """The lines ``mcdpr plan`` prints: planner, outcome, time [s], tree and path figures."""
    stats = plan.stats
    rows = [
        ("planner", plan.planner),
        ("success", "true" if plan.success else "false"),
        ("planning time", f"{wall_s:.3f} s (wall clock)"),
        ("nodes", _fmt(stats.get("nodes"), "d")),
        ("search", _search_line(stats)),
        ("waypoints", str(len(plan.waypoints["t"]))),
        ("duration", _fmt(plan.duration if len(plan.trajectory["t"]) else None, ".2f", "s")),
        ("path length", _fmt(plan.path_length if len(plan.waypoints["t"]) else None, ".3f",
                             "m")),
        ("average γ", _fmt(plan.gamma_avg, ".3f")),
        ("wrote", out),
    ]
    if not plan.success and len(plan.waypoints["t"]):  # a failed attempt's path, not a plan
        attempt = {"waypoints", "duration", "path length", "average γ"}
        rows = [(key, f"{value} (the last failed attempt's)"
                 if key in attempt and value != "n/a" else value) for key, value in rows]
    return [f"  {key:<14} {value}" for key, value in rows]


def cmd_plan(args: argparse.Namespace) -> int:
    """Plan one scenario and write the mcdpr-plan/1 file (exit 1 when no plan was found)."""
    if args.list_planners:
        for name, text in planner_descriptions().items():
            print(f"{name:<16} {text}")
        return 0
    if not args.out:
        raise UserError("plan: give --out PLAN.json (or --list-planners)")
    from planners.collaborative import PlanOptions, plan_scenario

    with user_input():  # everything before the planning budget is spent
        check_planner(args.planner, known_planners())
        check_planner_extra(args.planner)
        time_limit = check_time_limit(args.time_limit)
        seed = check_seed(args.seed)
        scenario = _problem(args)
        tip_margin, clearance = check_margin_args(args)
        max_iterations = check_max_iterations(args.max_iterations)
        check_output_file(args.out, "--out")  # last: a bad input leaves no --out folder behind
        check_distinct(args.out, args.scenario, "--out")
    t0 = time.perf_counter()
    plan = plan_scenario(scenario, args.planner, seed=seed, time_limit=time_limit,
                         options=PlanOptions(ee_mode=args.ee_mode, tip_margin=tip_margin,
                                             clearance=clearance,
                                             restart_after=args.restart_after),
                         max_iterations=max_iterations)
    wall_s = time.perf_counter() - t0
    if not plan.success and not plan.message.strip():  # say why, in the file too
        plan.message = (f"the time limit of {time_limit:g} s ran out before the first attempt"
                        if not plan.stats.get("attempts") else "the planner gave no reason")
    plan.write(args.out, record_time=args.record_time)
    print(f"mcdpr plan: {'plan found' if plan.success else 'no plan found'}")
    print("\n".join(plan_summary(plan, wall_s, args.out)))
    if not plan.success:
        print(f"mcdpr plan: no plan found: {' '.join(plan.message.split())}", file=sys.stderr)
        return 1
    return 0


# -- mcdpr plot ---------------------------------------------------------------------------

def _read_plan_file(path: str, verify: bool) -> Any:
    """The plan file at ``path``; with ``verify`` a successful plan is checked against the
    constraints (:func:`mcdpr_gym.plan.plan_problems`), a failed one only for its scenario: its
    waypoints are the failed attempt's, which may break them (that is why it failed), and are
    drawn as they are, with a note on stderr."""
    from mcdpr_gym.plan import plan_params, plan_problems, raise_problems, read_plan
    from mcdpr_gym.scenario import scenario_problems

    plan = read_plan(path)
    if not verify:
        return plan
    if plan.success:
        raise_problems(path, plan_problems(plan))
        return plan
    problems = scenario_problems(plan.scenario, plan_params(plan.scenario, plan.params))
    raise_problems(path, [f"scenario: {p}" for p in problems])
    if len(plan.waypoints["t"]):
        print(f"mcdpr plot: {path} is a failed plan (success = false): its waypoints are the "
              "failed attempt's, drawn unchecked", file=sys.stderr)
    return plan


def cmd_plot(args: argparse.Namespace) -> int:
    """Write the figures of a plan file as PNG files into --out and print their paths. A
    successful plan is checked against the constraints first, a failed one for its scenario
    (``--no-verify``: neither; :func:`_read_plan_file`)."""
    try:
        from planners.plot import FIGURES, check_waypoint, plot_plan
    except ModuleNotFoundError as exc:
        if exc.name and exc.name.split(".")[0] in ("matplotlib", "mpl_toolkits"):
            raise UserError("plot: matplotlib is not installed (a dependency of mcdpr-gym); "
                            "pip install matplotlib") from None
        raise
    with user_input():  # --out's names, the plan, then --out made: a bad plan leaves no folder
        check_folder_name(args.out, "--out")
        for name in FIGURES:  # a folder in a figure's place: refused before any drawing
            check_output_name(Path(args.out) / name, "--out")
        plan = _read_plan_file(args.plan, verify=not args.no_verify)
        try:
            check_waypoint(plan, args.waypoint)
        except ValueError as exc:
            raise ValueError(f"--waypoint: {exc}") from None
        check_writable_dir(args.out, "--out")
    for path in plot_plan(plan, args.out, waypoint=args.waypoint):
        print(path)
    return 0


# -- mcdpr batch --------------------------------------------------------------------------

def parse_planner_list(text: str, known: dict[str, Any]) -> list[str]:
    """``a,b,…`` → the names, checked: known, at least one, no repeats."""
    names = [p.strip() for p in text.split(",") if p.strip()]
    if not names:
        raise UserError("--planners: expected a comma-separated list of planner names")
    for name in names:
        check_planner(name, known)
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise UserError(f"--planners: {', '.join(repeated)} given more than once")
    return names


def add_execution_args(p: argparse.ArgumentParser) -> None:
    """``--backend``, ``--jobs``, ``--ray-address`` and ``--chunk-size`` (docs/scaling.md)."""
    g = p.add_argument_group("execution (see docs/scaling.md)")
    g.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local: a process pool on this machine (default); ray: Ray tasks, "
                   "on a local Ray or the cluster of --ray-address (pip install 'mcdpr-gym[ray]')")
    g.add_argument("--jobs", type=int, default=None, metavar="J",
                   help="workers (default: every CPU available; 1 = in this process). With "
                   "--backend ray: the CPUs of the local Ray it starts")
    g.add_argument("--ray-address", default=None, metavar="ADDR",
                   help="connect to this Ray cluster (e.g. auto, or ray://head:10001) "
                   "instead of starting a local one")
    g.add_argument("--chunk-size", type=int, default=None, metavar="K",
                   help="tasks per worker job (default: 1 locally; on Ray about 8 chunks per "
                   "CPU, at most 16 tasks each)")


def check_execution_args(args: argparse.Namespace) -> None:
    """``ValueError`` naming the flag for bad execution flags (or Ray missing). ``--jobs`` beyond
    the CPUs available (local workers, or a local Ray) is capped at them, with a note on
    stderr: more single-threaded workers than CPUs only share them."""
    from mcdpr_gym.execution import available_cpus, check_backend, check_ray_address

    check_backend(args.backend, args.jobs, args.ray_address, args.chunk_size)
    if args.backend == "ray" and args.ray_address:
        check_ray_address(args.ray_address)  # before any work: Ray retries for minutes
    cpus = available_cpus()
    if args.jobs is not None and args.jobs > cpus and not args.ray_address:
        print(f"mcdpr: --jobs {args.jobs}: capped at the {cpus} CPU(s) available",
              file=sys.stderr)
        args.jobs = cpus


def execution_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """The execution-layer keyword arguments of a command's execution flags."""
    return {"backend": args.backend, "jobs": args.jobs, "ray_address": args.ray_address,
            "chunk_size": args.chunk_size}


def execution_label(args: argparse.Namespace) -> str:
    """``"2 local worker(s)"``, ``"ray at ADDR"``, … for the footer of a table."""
    from mcdpr_gym.execution import available_cpus

    if args.backend == "ray" and args.ray_address:
        return f"Ray cluster at {args.ray_address}"
    jobs = args.jobs or available_cpus()
    if args.backend == "local" and jobs == 1:
        return "1 worker (in-process)"
    return f"{jobs} {'Ray' if args.backend == 'ray' else 'local'} worker(s)"


def _check_batch_args(args: argparse.Namespace) -> list[str]:
    """The planner names of a ``batch`` call; ``ValueError`` for any bad flag (the output
    locations included, so that a long batch cannot fail at the end)."""
    from mcdpr_gym.config import get_preset

    if not 1 <= args.runs <= MAX_RUNS:
        raise UserError(f"--runs = {args.runs}: expected an integer in [1, {MAX_RUNS}]")
    check_execution_args(args)
    check_seed(args.first_seed, "--first-seed")
    check_seed(args.first_seed + args.runs - 1, "--first-seed + --runs - 1")
    check_time_limit(args.time_limit)
    check_max_iterations(args.max_iterations)
    check_margin_args(args)
    get_preset(args.preset)
    names = parse_planner_list(args.planners, known_planners())
    for name in names:
        check_planner_extra(name)
    out = check_writable_dir(args.out, "--out")
    for name in ("runs.csv", "table.md", JOURNAL):  # written at the end: checked before any run
        check_output_file(out / name, "--out")
    if args.arena_db:
        check_output_file(args.arena_db, "--arena-db")
    return names


JOURNAL = "runs.jsonl"  # a batch's record of finished runs, in its --out folder


def cmd_batch(args: argparse.Namespace) -> int:
    """Run every planner on the same N seeded scenarios; write runs.csv and table.md. Every
    finished run is recorded in ``--out/runs.jsonl`` at once; the same command run again skips
    the runs recorded there (resume after an interruption)."""
    from mcdpr_gym.execution import JournalInUse, backend_session
    from planners import batch

    with user_input():
        planners = _check_batch_args(args)
    seeds = range(args.first_seed, args.first_seed + args.runs)
    # seed-major: a batch stopped early still has every planner on the same seeds
    specs = [batch.RunSpec(p, s, args.time_limit, args.preset, args.max_iterations,
                           args.tip_margin, args.clearance, args.restart_after)
             for s in seeds for p in planners]
    out = Path(args.out)
    with contextlib.ExitStack() as stack:
        with user_input():  # a bad --ray-address: exit 2 before any run
            stack.enter_context(backend_session(args.backend, args.jobs, args.ray_address))
        try:
            rows = batch.run_batch(specs, journal=out / JOURNAL, **execution_kwargs(args))
        except JournalInUse as exc:  # raised before any run: another batch on this --out
            raise UserError(str(exc)) from None
    csv_path = write_text_atomic(out / "runs.csv", batch.rows_to_csv(rows))
    summaries = batch.summarize(rows, planners)
    footer = batch.machine_line(args.runs, args.time_limit, args.first_seed,
                                execution_label(args)) + batch.settings_line(
        args.preset, args.max_iterations, args.tip_margin, args.clearance, args.restart_after)
    ratios = [r for r in batch.pair_ratios(summaries) if r.a == planners[0]]
    common = batch.common_success_ratios(rows, planners[0], planners[1:])
    table = batch.table_markdown(summaries, ratios, footer, common)
    md_path = write_text_atomic(out / "table.md", table)
    print(table, end="")
    print(f"\nwrote {csv_path} and {md_path}")
    if args.arena_db:
        from planners.arena import write_arena_db

        db = write_arena_db(rows, args.arena_db, experiment=f"mcdpr-{args.preset}-{args.runs}",
                            time_limit=args.time_limit)
        print(f"wrote {db} (Planner Arena database: plannerarena {db})")
    return 0


# -- registration -------------------------------------------------------------------------

def _add_plan(sub: Any) -> None:
    p = sub.add_parser("plan", help="plan a scenario and write a mcdpr-plan/1 file",
                       description="Plan the bases and the end-effector for the paper scenario "
                       "of --seed, or a --scenario file, and write the plan file. Exit 0 on "
                       "success, 1 when no plan was found (the file is still written), 2 on "
                       "bad input.")
    p.add_argument("--preset", default=None, help=f"{PRESET_HELP} (default: paper, or the "
                   "scenario file's)")
    p.add_argument("--seed", type=int, default=0, help="scenario seed, and the planner's RNG "
                   "seed (with --scenario, only the latter); default 0")
    p.add_argument("--scenario", metavar="FILE", help="plan this mcdpr-scenario/1 file instead")
    p.add_argument("--planner", default=DEFAULT_PLANNER,
                   help=f"planner name (default: {DEFAULT_PLANNER}; see --list-planners)")
    p.add_argument("--time-limit", type=float, default=DEFAULT_TIME_LIMIT, metavar="S",
                   help=f"planning budget [s] (default: {DEFAULT_TIME_LIMIT:g})")
    p.add_argument("--max-iterations", type=int, default=None, metavar="N",
                   help=MAX_ITERATIONS_HELP)
    add_margin_args(p)
    p.add_argument("--ee-mode", choices=("dp", "greedy"), default="dp",
                   help="end-effector search: whole path at once (dp) or per waypoint (greedy)")
    p.add_argument("--record-time", action="store_true",
                   help="write the planning time into the file (then not byte-reproducible)")
    p.add_argument("--list-planners", action="store_true",
                   help="print the planner names with a one-line description and exit")
    p.add_argument("--out", metavar="PLAN.json", help="output plan file")
    p.set_defaults(func=cmd_plan)


def _add_plot(sub: Any) -> None:
    p = sub.add_parser("plot", help="write the figures of a plan file",
                       description="Write the figures of a mcdpr-plan/1 file (top view, 3-D "
                       "view, velocities, distances, γ map, wheel speeds, γ) as PNG files.")
    p.add_argument("plan", metavar="PLAN.json", help="plan file")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--waypoint", type=int, default=None, metavar="K",
                   help="waypoint of the γ map (default: the middle one)")
    p.add_argument("--no-verify", action="store_true",
                   help="do not check the plan against the constraints (the file's types and "
                   "numbers are checked still): to look at a broken plan")
    p.set_defaults(func=cmd_plot)


def _add_batch(sub: Any) -> None:
    p = sub.add_parser("batch", help="the paper's batch evaluation (Table 2)",
                       description="Run every planner on the same N seeded scenarios (seeds "
                       "S0..S0+N-1), each run single-threaded, on a local process pool or Ray "
                       "(--backend), and write "
                       "DIR/runs.csv and DIR/table.md. Each finished run is recorded in "
                       "DIR/runs.jsonl at once; the same command run again skips the runs "
                       "recorded there, so an interrupted batch resumes.")
    p.add_argument("--runs", type=int, required=True, metavar="N",
                   help=f"scenarios per planner (at most {MAX_RUNS})")
    p.add_argument("--planners", required=True, metavar="A,B,...",
                   help="comma-separated planner names")
    p.add_argument("--time-limit", type=float, default=DEFAULT_TIME_LIMIT, metavar="S",
                   help=f"planning budget per run [s] (default: {DEFAULT_TIME_LIMIT:g})")
    p.add_argument("--max-iterations", type=int, default=None, metavar="N",
                   help=MAX_ITERATIONS_HELP)
    add_margin_args(p)
    p.add_argument("--first-seed", type=int, default=0, metavar="S0",
                   help="first scenario seed (default: 0)")
    p.add_argument("--preset", default="paper", help=f"{PRESET_HELP} (default: paper)")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--arena-db", metavar="FILE.db", help="also write the runs as a Planner Arena "
                   "(OMPL benchmark) database")
    add_execution_args(p)
    p.set_defaults(func=cmd_batch)


def cmd_arena(args: argparse.Namespace) -> int:
    """Convert a batch's runs.csv into a Planner Arena database."""
    from planners import batch
    from planners.arena import write_arena_db

    check_time_limit(args.time_limit)
    with user_input():
        check_output_file(args.out, "--out")
        check_distinct(args.out, args.runs_csv, "--out")
        rows = batch.read_runs_csv(args.runs_csv)
    if not rows or "planner" not in rows[0]:
        raise UserError(f"{args.runs_csv}: expected the runs.csv of mcdpr batch "
                         "(a header with planner, seed, success, ...) and at least one run")
    db = write_arena_db(rows, args.out, experiment=args.experiment, time_limit=args.time_limit)
    print(f"wrote {db} ({len(rows)} runs; view it with: plannerarena {db})")
    return 0


def _add_arena(sub: Any) -> None:
    p = sub.add_parser("arena", help="convert a batch's runs.csv to a Planner Arena database",
                       description="Write the runs of a `mcdpr batch` runs.csv as an SQLite "
                       "database in the schema of OMPL's benchmark tools, for Planner Arena "
                       "(pip install plannerarena).")
    p.add_argument("runs_csv", metavar="RUNS.csv", help="runs.csv written by mcdpr batch")
    p.add_argument("--out", required=True, metavar="FILE.db", help="database to write")
    p.add_argument("--time-limit", type=float, default=DEFAULT_TIME_LIMIT, metavar="S",
                   help=f"the batch's time limit per run [s] (default: {DEFAULT_TIME_LIMIT:g})")
    p.add_argument("--experiment", default="mcdpr-batch", help="experiment name")
    p.set_defaults(func=cmd_arena)


# -- mcdpr replay -------------------------------------------------------------------------

def cmd_replay(args: argparse.Namespace) -> int:
    """Replay a plan in the env, print the tracking errors (exit 1 if the goal is not reached).
    The plan is checked against the constraints first (``--no-verify``: not)."""
    from mcdpr_gym.plan import plan_problems, raise_problems, read_plan
    from planners.replay import (
        VIDEO_SUFFIXES,
        check_frame_size,
        check_video_writer,
        replay_plan,
    )

    with user_input():
        plan = read_plan(args.plan)
        if not plan.success:  # before its waypoints are checked: those of the failed attempt
            raise UserError(f"{args.plan}: not a successful plan (success = false); nothing "
                            "to replay")
        if not args.no_verify:
            raise_problems(args.plan, plan_problems(plan))
        if len(plan.trajectory["t"]) < 2:
            raise UserError(f"{args.plan}: trajectory: {len(plan.trajectory['t'])} sample(s), "
                            "expected at least two to replay")
        if args.video:
            check_output_file(args.video, "--video")
            if Path(args.video).suffix.lower() not in VIDEO_SUFFIXES:
                raise UserError(f"--video {args.video}: expected a "
                                f"{' or '.join(VIDEO_SUFFIXES)} file")
            check_video_writer(args.video)
        if not 1 <= args.every <= MAX_EVERY:
            raise UserError(f"--every = {args.every}: expected an integer in [1, {MAX_EVERY}]")
        check_frame_size(args.width, args.height, prefix="--")
    res = replay_plan(plan, backend=args.backend, video=args.video, every=args.every,
                      width=args.width, height=args.height, progress=not args.quiet)
    s = res.summary()
    print(f"mcdpr replay: {res.termination} after {res.sim_time:.1f} s simulated ({args.backend})")
    print(f"  tracking error, bases (worst column): max {100 * s['base_max']:.2f} cm, "
          f"mean {100 * s['base_mean']:.2f} cm   [paper, CoppeliaSim: max 2.8 cm]")
    print(f"  tracking error, end-effector:         max {100 * s['ee_max']:.2f} cm, "
          f"mean {100 * s['ee_mean']:.2f} cm   [paper, CoppeliaSim: max 4.1 cm]")
    if args.video:
        print(f"  video: {args.video} ({res.frames} frames)")
    return 0 if res.termination == "success" else 1


def _add_replay(sub: Any) -> None:
    p = sub.add_parser("replay", help="replay a plan in PyBullet and report the tracking error",
                       description="Replay a mcdpr-plan/1 file in the environment: the plan is "
                       "retimed to the env's speed limits and tracked through the env's actions "
                       "(differential drive, cable lengths); prints the tracking errors of the "
                       "bases and the end-effector and optionally writes a video. Exit 0 when "
                       "the goal is reached, 1 when the episode ends otherwise, 2 on bad input.")
    p.add_argument("plan", metavar="PLAN.json", help="plan file (a successful plan)")
    p.add_argument("--video", metavar="OUT.gif", default=None,
                   help="write a video (.gif; .mp4 needs imageio-ffmpeg)")
    p.add_argument("--backend", choices=("bullet", "kinematic"), default="bullet",
                   help="PyBullet physics (default) or the kinematic model")
    p.add_argument("--every", type=int, default=3, metavar="K",
                   help=f"film every K-th env step, 1 to {MAX_EVERY} (default 3: 0.3 s)")
    p.add_argument("--width", type=int, default=320, help="video width [px] (16 to 1920)")
    p.add_argument("--height", type=int, default=240, help="video height [px] (16 to 1080)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--no-verify", action="store_true",
                   help="do not check the plan against the constraints (the file's types and "
                   "numbers are checked still): to look at a broken plan")
    p.set_defaults(func=cmd_replay)


def add_commands(sub: Any) -> None:
    """The planner layer's commands: ``plan``, ``plot``, ``batch``, ``arena``, ``replay``."""
    _add_plan(sub)
    _add_plot(sub)
    _add_arena(sub)
    _add_batch(sub)
    _add_replay(sub)
