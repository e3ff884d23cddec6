"""Do a batch's timed plans take the end-effector through a base's lifting column, and is that why
they fail in PyBullet?

Reads ``WORK/runs.jsonl`` and ``WORK/plans/SEED.json`` of ``scripts/replay_batch.py`` and, per
successful plan, the smallest clearance [m] between the cube and any column along its trajectory
(``mcdpr_gym.model.constraints.column_clearance_margin`` with ``L_c = 0``; column radius 0.03 m,
up to the upper exit height, as in the PyBullet model). Prints how many plans touch a column and
how the replays of those with and without contact ended ("bad": not reached, or tracked worse
than the paper's 2.8 cm / 4.1 cm).

    python scripts/column_contacts.py results/plans-in-pybullet/before-column-fix --plans /tmp/w
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mcdpr_gym.cli import script_parser
from mcdpr_gym.config import RobotConfig
from mcdpr_gym.model.constraints import column_clearance_margin


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("work", help="replay_batch's folder (runs.jsonl)")
    ap.add_argument("--plans", default=None, help="folder of the plans (default: WORK/plans)")
    args = ap.parse_args()
    work = Path(args.work)
    plans = Path(args.plans) if args.plans else work / "plans"
    if not (work / "runs.jsonl").is_file():
        ap.error(f"{work}: expected the folder of a replay_batch run (with runs.jsonl)")
    rows = [json.loads(line)["row"] for line in open(work / "runs.jsonl", encoding="utf-8")]
    robot = RobotConfig()
    counts = {(c, b): 0 for c in (True, False) for b in (True, False)}
    for r in rows:
        if not r.get("planned"):
            continue
        doc = json.loads((plans / f"{r['seed']}.json").read_text())
        bases = np.asarray(doc["trajectory"]["bases"], dtype=float)
        ee = np.asarray(doc["trajectory"]["ee"], dtype=float)
        contact = bool(column_clearance_margin(bases, ee, robot, 0.0).min() <= 0.0)
        bad = r.get("end") != "success" or r["base_max_cm"] > 2.8 or r["ee_max_cm"] > 4.1
        counts[(contact, bad)] += 1
    print("| cube touches a column | replays bad | replays fine |\n|---|---:|---:|")
    for contact in (True, False):
        print(f"| {'yes' if contact else 'no'} | {counts[(contact, True)]} | "
              f"{counts[(contact, False)]} |")


if __name__ == "__main__":
    main()
