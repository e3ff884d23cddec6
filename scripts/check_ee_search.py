"""How much the coarse-to-fine end-effector search gives away against the full fine grid.

For base configurations taken from planned paths (``--seeds`` paper scenarios, every
``--every``-th waypoint), compares the best γ found by :func:`planners.ee_search.search`
(grid of ``2·grid_step``, then a 3×3×3 refinement at ``grid_step``) with the exhaustive argmax
over the fine grid at ``grid_step``, both under the planner's robust margins (no extra poses).
Prints the share of waypoints where both agree within 0.01, and the median and worst γ loss.

Usage: ``python scripts/check_ee_search.py --seeds 5 --every 6``. Exit 1 with one line when no
plan succeeds (nothing to compare).
"""

from __future__ import annotations

import sys
import time

import numpy as np
from tqdm import tqdm

from mcdpr_gym.cli import float_in, int_at_least, script_parser
from mcdpr_gym.model.indices import performance
from mcdpr_gym.scenario import scenario_from_seed
from planners.collaborative import plan_scenario
from planners.ee_search import grid, search, z_range
from planners.validity import Checker


def exhaustive_best(checker: Checker, bases: np.ndarray, step: float) -> float:
    """Highest γ over the feasible cells of the full grid at ``step`` [m] (``-inf`` if none)."""
    z_lo, z_hi = z_range(checker)
    P = grid(bases, step, z_lo, z_hi)
    ok = checker.ee_margins(bases, P, slack=checker.slack) > 0.0
    if not ok.any():
        return -np.inf
    return float(performance(bases, P[ok], checker.preset.robot)[2].max())


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--seeds", type=int_at_least(1), default=5, help="paper scenarios 0..N-1")
    ap.add_argument("--every", type=int_at_least(1), default=6,
                    help="take every k-th waypoint")
    ap.add_argument("--time-limit", type=float_in(0.0, lo_open=True), default=30.0,
                    help="planning budget per scenario [s] (default: 30)")
    args = ap.parse_args()
    cases = []
    for seed in range(args.seeds):
        scn = scenario_from_seed(seed)
        plan = plan_scenario(scn, seed=seed, time_limit=args.time_limit)
        if plan.success:
            cases += [(scn, b) for b in plan.waypoints["bases"][1:-1: args.every]]
    if not cases:
        sys.exit(f"check_ee_search.py: no waypoint to compare: no plan of scenarios "
                 f"0..{args.seeds - 1} succeeded within {args.time_limit:g} s")
    losses, t_fast, t_full = [], 0.0, 0.0
    for scn, bases in tqdm(cases, desc="waypoints"):
        checker = Checker(scn, scn.resolve())
        step = checker.preset.planner.grid_step
        t0 = time.perf_counter()
        cells = search(checker, bases, step)
        t1 = time.perf_counter()
        best = exhaustive_best(checker, bases, step)
        t_full += time.perf_counter() - t1
        t_fast += t1 - t0
        fast = float(cells.gamma[0]) if len(cells.gamma) else -np.inf
        if np.isfinite(best):
            losses.append(best - fast if np.isfinite(fast) else np.inf)
    losses = np.array(losses)
    if not len(losses):
        sys.exit(f"check_ee_search.py: none of the {len(cases)} waypoints has a feasible cell "
                 f"on the full grid")
    print(f"{len(losses)} waypoints from {args.seeds} plans (grid step {step:g} m)")
    print(f"coarse-to-fine within 0.01 of the full grid: {np.mean(losses <= 0.01):.1%}")
    print(f"γ loss: median {np.median(losses):.4f}, worst {np.max(losses):.4f}")
    print(f"time per waypoint: coarse-to-fine {1e3 * t_fast / len(cases):.1f} ms, "
          f"full grid {1e3 * t_full / len(cases):.1f} ms")


if __name__ == "__main__":
    main()
