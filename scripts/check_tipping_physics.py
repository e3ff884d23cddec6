"""Agreement of the model's tipping prediction (eq. 12–13) with PyBullet, on random cases.

For ``--cases`` random single-base cases (:func:`mcdpr_gym.sim.tipping_check.random_case`), the
model predicts a tip when a tipping moment is positive; PyBullet pulls the base with the same
cable forces for ``--duration`` s (default 1) and reports its tilt. Prints the agreement rate
overall and away from the boundary (|largest moment| > 1 N·m), and the confusion counts.
``--physics-hz`` sets the physics rate (default 240 Hz, PyBullet's own; the env runs at
``EnvConfig.physics_hz``).

Usage: ``python scripts/check_tipping_physics.py --cases 500 --seed 0 [--physics-hz 120]``.
"""

from __future__ import annotations

import numpy as np
from tqdm import tqdm

from mcdpr_gym.cli import float_in, int_at_least, script_parser
from mcdpr_gym.config import get_preset
from mcdpr_gym.sim.tipping_check import TIP_ANGLE, predicted_moments, random_case, simulate_tip


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--cases", type=int_at_least(1), default=500, help="random cases")
    ap.add_argument("--seed", type=int_at_least(0), default=0, help="seed of the cases")
    ap.add_argument("--duration", type=float_in(0.0, 60.0, lo_open=True), default=1.0,
                    help="how long the cables pull [s] (default 1, at most 60)")
    ap.add_argument("--physics-hz", type=float_in(0.0, 10_000.0, lo_open=True), default=240.0,
                    help="physics rate of the check [Hz] (default 240, at most 10000)")
    args = ap.parse_args()
    robot = get_preset("paper").robot
    rng = np.random.default_rng(args.seed)
    moments, tipped = [], []
    for _ in tqdm(range(args.cases), desc="cases"):
        case = random_case(rng, robot)
        moments.append(float(predicted_moments(case, robot).max()))
        tipped.append(simulate_tip(case, robot, args.duration, 1.0 / args.physics_hz) > TIP_ANGLE)
    m, sim = np.array(moments), np.array(tipped)
    pred = m > 0.0
    clear = np.abs(m) > 1.0
    print(f"{args.cases} cases at {args.physics_hz:g} Hz, {args.duration:g} s: model predicts "
          f"{pred.sum()} tips, PyBullet shows {sim.sum()}")
    away = np.mean(pred[clear] == sim[clear])
    print(f"agreement: {np.mean(pred == sim):.1%} overall, {away:.1%} with |moment| > 1 N·m "
          f"({clear.sum()} cases)")
    print(f"predicted tip, did not tip: {np.sum(pred & ~sim)}; "
          f"predicted stable, tipped: {np.sum(~pred & sim)}")


if __name__ == "__main__":
    main()
