"""How much the coarse-to-fine end-effector search gives away against the full fine grid.

For base configurations taken from planned paths (``--seeds`` paper scenarios, every
``--every``-th waypoint), compares the best γ found by :func:`planners.ee_search.search`
(grid of ``2·grid_step``, then a 3×3×3 refinement at ``grid_step``) with the exhaustive argmax
over the fine grid at ``grid_step``, both under the planner's robust margins (no extra poses).
Prints the share of waypoints where both agree within 0.01, and the median and worst γ loss.

Usage: ``python scripts/check_ee_search.py --seeds 5 --every 6``.
"""

from __future__ import annotations

import time

import numpy as np
from tqdm import tqdm

from mcdpr_gym.cli import int_at_least, script_parser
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
    ap = script_parser(__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int_at_least(1), default=5, help="paper scenarios 0..N-1")
    ap.add_argument("--every", type=int_at_least(1), default=6,
                    help="take every k-th waypoint")
    args = ap.parse_args()
    cases = []
    for seed in range(args.seeds):
        scn = scenario_from_seed(seed)
        plan = plan_scenario(scn, seed=seed, time_limit=30.0)
        if plan.success:
            cases += [(scn, b) for b in plan.waypoints["bases"][1:-1: args.every]]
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
    print(f"{len(losses)} waypoints from {args.seeds} plans (grid step {step:g} m)")
    print(f"coarse-to-fine within 0.01 of the full grid: {np.mean(losses <= 0.01):.1%}")
    print(f"γ loss: median {np.median(losses):.4f}, worst {np.max(losses):.4f}")
    print(f"time per waypoint: coarse-to-fine {1e3 * t_fast / len(cases):.1f} ms, "
          f"full grid {1e3 * t_full / len(cases):.1f} ms")


if __name__ == "__main__":
    main()
