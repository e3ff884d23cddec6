"""What a route walk does (docs/planner.md, "Route walks"): per scenario, the tree of the plain
adaptive base search beside the trees of the same search with a route walked first (the
visibility graph's route, and the oracle's: a solved path of the same scenario, an upper bound
no one can run), each titled with its iterations and collision checks; the route is dashed,
the path found is black. Prints one line per search.

    python scripts/plot_route_walks.py --seeds 100000-100002 \\
        --out results/learned-sampler-2026-12-25/route-walks.png

Seeds from 100 000 are held out (the training scenes are 0–10 999).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from agents.sampler_data import MAX_ITERATIONS, base_search, oracle_pool, search_checker
from mcdpr_gym.cli import int_at_least, script_parser
from mcdpr_gym.config import PRESETS
from mcdpr_gym.io import check_output_file
from planners.cli import parse_seeds
from planners.visibility import visibility_route

COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")  # bases 1–4
SOURCES = ("plain", "visibility", "oracle")


def searches(seed: int, preset: str, max_iterations: int) -> list[dict]:
    """The plain search and the two walked ones on scenario ``seed``: per search its source,
    route ``(N, 4, 2)`` [m] (empty for the plain one), result, collision checks, CPU time [s]
    and scenario."""
    out = []
    for source in SOURCES:
        checker = search_checker(seed, preset)
        if source == "plain":
            route = np.zeros((0, 4, 2))
        elif source == "visibility":
            route = visibility_route(checker)
        else:
            route = oracle_pool(seed, preset, max_iterations)
        res, chk, cpu = base_search(seed, preset, None, max_iterations, checker=checker,
                                    routes=[route])  # an empty route: the plain search
        out.append({"source": source, "route": route, "res": res, "checks": chk.collision_checks,
                    "cpu_s": cpu, "scenario": chk.scenario})
    return out


def _tree_lines(tree) -> np.ndarray:
    """Each base's tree edges ``(4, n - 1, 2, 2)`` [m]: parent position, child position."""
    child = np.arange(1, tree.n)
    return np.stack([tree.pos[tree.parent[child]], tree.pos[child]], axis=2).transpose(1, 0, 2, 3)


def _figure(shown: list[tuple[int, object, list[dict]]], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    from mcdpr_gym.io import atomic_target

    fig, axes = plt.subplots(len(shown), len(SOURCES), figsize=(5 * len(SOURCES),
                             4 * len(shown)), squeeze=False)
    for row, (seed, scn, runs) in zip(axes, shown, strict=True):
        for ax, run in zip(row, runs, strict=True):
            for x, y, r, _ in np.asarray(scn.obstacles):
                ax.add_patch(plt.Circle((x, y), r, color="0.45"))
            res = run["res"]
            for j, lines in enumerate(_tree_lines(res.tree)):
                ax.add_collection(LineCollection(lines, colors=COLOURS[j], linewidths=0.4,
                                                 alpha=0.5))
                if len(run["route"]):
                    ax.plot(run["route"][:, j, 0], run["route"][:, j, 1], "--", color="0.2",
                            lw=0.8)
                if res.success:
                    path = res.tree.pos[res.path]
                    ax.plot(path[:, j, 0], path[:, j, 1], color="k", lw=1.2)
            ax.set_xlim(scn.arena[0], scn.arena[2])
            ax.set_ylim(scn.arena[1], scn.arena[3])
            ax.set_aspect("equal")
            walked = "no route" if run["source"] == "plain" else f"{run['source']} route walked"
            ax.set_title(f"seed {seed}, {walked}: {'solved' if res.success else 'unsolved'}, "
                         f"{res.iterations} iterations, {run['checks']} checks, "
                         f"{res.tree.n} vertices", fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_target(out) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--seeds", default="100000-100002", help="scenario seeds (one figure row each)")
    ap.add_argument("--preset", default="paper", choices=sorted(PRESETS), help="scene family")
    ap.add_argument("--max-iterations", type=int_at_least(1), default=MAX_ITERATIONS,
                    help="work budget of each search [iterations]")
    ap.add_argument("--out", type=Path, required=True, help="the PNG to write")
    args = ap.parse_args()
    try:
        seeds = parse_seeds(args.seeds)
    except ValueError as exc:
        ap.error(f"--seeds {exc}")
    try:
        check_output_file(args.out, "--out")  # a folder: exit 2 before the searches
    except ValueError as exc:
        ap.error(str(exc))
    shown = []
    for seed in seeds:
        runs = searches(seed, args.preset, args.max_iterations)
        for run in runs:
            res = run["res"]
            print(f"seed {seed} {run['source']:>10}: success {res.success}, iterations "
                  f"{res.iterations}, checks {run['checks']}, vertices {res.tree.n}, search CPU "
                  f"{run['cpu_s']:.3f} s")
        shown.append((seed, runs[0]["scenario"], runs))
    _figure(shown, args.out)
    print(f"figure: {args.out}")


if __name__ == "__main__":
    main()
