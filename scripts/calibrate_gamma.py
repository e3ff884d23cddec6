"""How the unknown robot values set γ: the calibration behind docs/model.md.

For paper scenarios (seeds 0..N−1), the formation moves on a straight line from its start square
to its goal square (obstacles ignored: this checks the robot, not the planner), bases heading
along the direction of travel. At each of 20 stations, the end-effector takes the best cell of a
5 cm grid over the formation's bounding box (z from 0.3 to 1.5 m) that satisfies eq. 6 and
eq. 7 (closed form or LP); the mean of that best γ along the path is reported per variant of the
base mass and tension range. The paper's Table 2 averages lie between 1.09 and 1.43.

Usage: ``python scripts/calibrate_gamma.py [--seeds 10]``.
"""

from __future__ import annotations

import numpy as np

from mcdpr_gym.cli import int_at_least, script_parser
from mcdpr_gym.config import get_preset
from mcdpr_gym.model.constraints import cable_length_margin
from mcdpr_gym.model.indices import cable_state, performance
from mcdpr_gym.model.statics import wrench_feasibility
from mcdpr_gym.scenario import scenario_from_seed

VARIANTS = [  # (base mass [kg], t_min [N], t_max [N])
    (20.0, 5.0, 60.0),
    (30.0, 5.0, 60.0),
    (40.0, 5.0, 60.0),
    (30.0, 5.0, 40.0),
]


def best_gamma(bases: np.ndarray, preset) -> float:
    """Largest γ over a grid of the formation's box among cells meeting eq. 6 and eq. 7."""
    lo, hi = bases[:, :2].min(axis=0), bases[:, :2].max(axis=0)
    xs, ys = np.arange(lo[0], hi[0], 0.05), np.arange(lo[1], hi[1], 0.05)
    zs = np.arange(0.3, 1.5, 0.05)
    P = np.stack(np.meshgrid(xs, ys, zs, indexing="ij"), axis=-1).reshape(-1, 3)
    _, _, g = performance(bases, P, preset.robot)
    cs = cable_state(bases, P, preset.robot)
    lim = preset.constraints
    ok = cable_length_margin(cs.length, lim.l_min, lim.l_max).min(axis=-1) >= 0
    for k in np.argsort(-np.where(ok, g, -np.inf)):
        if not ok[k]:
            return float("nan")
        if wrench_feasibility(cs.u[k], cs.c0[k], cs.C[k], preset.robot).feasible:
            return float(g[k])
    return float("nan")


def mean_gamma_along_path(seed: int, preset) -> float:
    scn = scenario_from_seed(seed, preset)
    start, goal = scn.bases_start[:, :2], scn.bases_goal
    heading = np.arctan2(*(goal - start).T[::-1])
    out = []
    for s in np.linspace(0.0, 1.0, 20):
        xy = (1 - s) * start + s * goal
        out.append(best_gamma(np.column_stack([xy, heading]), preset))
    return float(np.nanmean(out))


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--seeds", type=int_at_least(1), default=10,
                    help="paper scenarios 0..N-1 (default 10)")
    args = ap.parse_args()
    base = get_preset("paper")
    print("base mass [kg]  t_min [N]  t_max [N]  mean γ along path (seeds)  min   max")
    for mass, t_min, t_max in VARIANTS:
        preset = base.with_params({"base_mass": mass, "t_min": t_min, "t_max": t_max})
        vals = [mean_gamma_along_path(s, preset) for s in range(args.seeds)]
        print(f"{mass:14.1f}  {t_min:9.1f}  {t_max:9.1f}  {np.mean(vals):26.3f}  "
              f"{np.min(vals):.3f} {np.max(vals):.3f}")


if __name__ == "__main__":
    main()
