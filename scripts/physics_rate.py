"""How low can the PyBullet physics rate go? The expert's plans replayed at several rates.

Each scenario seed of ``--preset`` is planned once, as ``mcdpr batch`` plans it (adaptive RRT,
``--time-limit`` seconds; the plan goes to ``WORK/plans/SEED.json`` and is reused by a later run,
as are the plans that ``scripts/replay_batch.py --work WORK`` wrote), and replayed as
``mcdpr replay`` replays it (its tracker, :class:`planners.expert.PlanTracker`, on
:func:`planners.replay.replay_scenario`) in ``MCDPR-v0`` at each
physics rate of ``--rates`` (``EnvConfig.physics_hz``; each a multiple of the 10 Hz control
rate). Prints, per rate, the outcome of every replay, the worst base and end-effector tracking
errors [cm] (the paper's CoppeliaSim figures: 2.8 and 4.1) and the wall time; the rows also go
to ``WORK/rates.csv``. The tipping agreement per rate is ``scripts/check_tipping_physics.py
--physics-hz``.

    python scripts/physics_rate.py --seeds 21000-21007 --rates 120,60,40,30 --work runs/rate
    python scripts/physics_rate.py --seeds 515000-515019 --preset paper-narrow --rates 80,120 \
        --work runs/narrow
"""

from __future__ import annotations

import csv
import io
import time
from pathlib import Path
from typing import Any

import numpy as np

from mcdpr_gym.cli import float_in, numbers_of, script_parser
from mcdpr_gym.config import PRESETS
from mcdpr_gym.io import check_writable_dir, write_text_atomic
from mcdpr_gym.plan import Plan, read_plan
from planners.cli import seeds_of_flag

COLUMNS = ("seed", "physics_hz", "end", "sim_s", "wall_s", "base_max_cm", "base_mean_cm",
           "ee_max_cm", "ee_mean_cm")
SETTLE_S = 10.0  # as planners.replay.SETTLE_S: time after the reference to reach the goal [s]


def plan_for(seed: int, work: Path, time_limit: float, preset: str = "paper") -> Plan:
    """The plan of scenario ``seed`` of ``preset``: read from ``work/plans`` when there (it must
    be that scenario's: ``ValueError`` otherwise, from :func:`saved_plan`), else planned."""
    from mcdpr_gym.scenario import scenario_from_seed
    from planners.collaborative import plan_scenario

    plan = saved_plan(seed, work, preset)
    if plan is None:
        plan = plan_scenario(scenario_from_seed(seed, preset), "adaptive-rrt", seed=seed,
                             time_limit=time_limit)
        plan.write(work / "plans" / f"{seed}.json")
    return plan


def saved_plan(seed: int, work: Path, preset: str) -> Plan | None:
    """The plan file ``work/plans/SEED.json`` if there is one; ``ValueError`` when it is another
    scenario's than seed ``seed`` of ``preset`` (the file keeps the scene, not the name)."""
    from mcdpr_gym.scenario import scenario_from_seed

    path = work / "plans" / f"{seed}.json"
    if not path.exists():
        return None
    plan = read_plan(path)
    if plan.scenario.block() != scenario_from_seed(seed, preset).block():
        raise ValueError(f"{path}: a plan of another scenario than seed {seed} of preset "
                         f"{preset!r}; use another --work or --preset")
    return plan


def replay(plan: Plan, physics_hz: float) -> dict[str, Any]:
    """Track ``plan`` in ``MCDPR-v0`` at ``physics_hz`` [Hz] (the loop of
    :func:`planners.replay.replay_plan`, with the env's physics rate as a parameter)."""
    from mcdpr_gym.envs.mcdpr_v0 import MCDPREnv
    from planners.expert import PlanTracker
    from planners.replay import replay_scenario

    env = MCDPREnv(backend="bullet", config={"physics_hz": physics_hz})
    t0 = time.perf_counter()
    try:
        env.reset(seed=0, options={"scenario": replay_scenario(plan)})
        tracker = PlanTracker(plan, env.active_preset, env.config)
        base, ee, end = [], [], "time limit"
        for _ in range(int(np.ceil((tracker.duration + SETTLE_S) / env.config.control_dt))):
            _, _, terminated, _, info = env.step(tracker.act(env.state["time"], env.state))
            b, e = tracker.errors(env.state["time"], env.state)
            base.append(b)
            ee.append(e)
            if terminated:
                end = info["termination"]
                break
        return {"physics_hz": physics_hz, "end": end, "sim_s": env.state["time"],
                "wall_s": time.perf_counter() - t0, "base_max_cm": 100 * max(base),
                "base_mean_cm": 100 * float(np.mean(base)), "ee_max_cm": 100 * max(ee),
                "ee_mean_cm": 100 * float(np.mean(ee))}
    finally:
        env.close()


def summary(rows: list[dict[str, Any]], rates: list[float]) -> str:
    """One line per rate: reached, worst and median-of-maxima tracking errors, wall time."""
    lines = [f"{'Hz':>5} {'reached':>8} {'base max':>9} {'median':>7} {'ee max':>7} "
             f"{'median':>7} {'wall s':>7}   [cm]"]
    for hz in rates:
        rs = [r for r in rows if r["physics_hz"] == hz]
        ok = [r for r in rs if r["end"] == "success"] or [{"base_max_cm": np.nan,
                                                            "ee_max_cm": np.nan}]
        b = [r["base_max_cm"] for r in ok]
        e = [r["ee_max_cm"] for r in ok]
        n_ok = sum(r["end"] == "success" for r in rs)
        lines.append(f"{hz:5g} {n_ok:>4}/{len(rs):<3} {max(b):9.2f} {np.median(b):7.2f} "
                     f"{max(e):7.2f} {np.median(e):7.2f} {sum(r['wall_s'] for r in rs):7.1f}")
    return "\n".join(lines)


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--seeds", default="21000-21007", help="scenario seeds, '0-9' or '1,4,7'")
    ap.add_argument("--rates", type=numbers_of(float_in(0.0, 10_000.0, lo_open=True)),
                    default="120,60,40,30", help="physics rates [Hz], comma-separated")
    ap.add_argument("--work", default="runs/physics-rate", help="folder for plans and rates.csv")
    ap.add_argument("--time-limit", type=float_in(0.0, lo_open=True), default=10.0,
                    help="planning time limit [s]")
    ap.add_argument("--preset", default="paper", choices=list(PRESETS),
                    help="the scenarios' preset")
    args = ap.parse_args()
    rates = args.rates
    try:
        work = check_writable_dir(args.work, "--work")
    except ValueError as exc:
        ap.error(str(exc))
    seeds = seeds_of_flag(args.seeds, "physics_rate")
    if seeds is None:
        ap.exit(2)
    rows = []
    for seed in seeds:
        try:
            saved_plan(seed, work, args.preset)  # a file of another scenario: exit 2
        except ValueError as exc:
            ap.error(str(exc))
        plan = plan_for(seed, work, args.time_limit, args.preset)
        if not plan.success:
            print(f"{seed}: no plan ({plan.message})")
            continue
        for hz in rates:
            row = {"seed": seed, **replay(plan, hz)}
            rows.append(row)
            print(f"{seed} {hz:5g} Hz {row['end']:<12} base {row['base_max_cm']:5.2f} cm, "
                  f"ee {row['ee_max_cm']:5.2f} cm, {row['wall_s']:5.1f} s", flush=True)
    buf = io.StringIO()
    writer = csv.DictWriter(buf, COLUMNS, lineterminator="\r\n")
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(work / "rates.csv", buf.getvalue())
    print(summary(rows, rates))


if __name__ == "__main__":
    main()
