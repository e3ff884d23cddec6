"""What the learned sampler draws: per scenario, the share of its proposals that satisfy eq. 2,
eq. 3 and the arena, and how close the valid ones come to the path the plain search found
(median over the path's configurations of the distance [m], RMS over the four bases, to the
nearest proposal), beside the same figures of the visibility-graph heuristic; and a figure of
the proposals over the scene.

    python scripts/check_learned_sampler.py --model checkpoints/sampler_flow.pt \\
        --seeds 100000-100003 --out results/learned-sampler/draws.png

Seeds from 100 000 are held out (the training scenes are 0–10 999).
"""

from __future__ import annotations

import statistics
from pathlib import Path

import numpy as np

from agents.learned_sampler import POOL, coverage, learned_pool, load_model
from agents.sampler_data import base_search, search_checker
from mcdpr_gym.cli import int_at_least, script_parser
from mcdpr_gym.config import PRESETS
from mcdpr_gym.io import check_output_file
from planners.cli import parse_seeds
from planners.visibility import visibility_pool


def median_coverage(path: np.ndarray, pool: np.ndarray) -> float:
    """Median over ``path (V, 4, 2)`` of :func:`agents.learned_sampler.coverage` [m]."""
    return float(np.median(coverage(path, pool)))


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--model", type=Path, default=Path("checkpoints/sampler_flow.pt"),
                    help="a saved learned-sampler model")
    ap.add_argument("--seeds", default="100000-100003", help="scenario seeds")
    ap.add_argument("--preset", default="paper", choices=sorted(PRESETS), help="scene family")
    ap.add_argument("--pool", type=int_at_least(1), default=POOL, help="proposals per scenario")
    ap.add_argument("--out", type=Path, default=None, help="a PNG of the first four scenarios")
    args = ap.parse_args()
    if not args.model.is_file():
        ap.error(f"--model {args.model}: no such file")
    try:
        model = load_model(args.model)
        seeds = parse_seeds(args.seeds)
        if args.out is not None:
            check_output_file(args.out, "--out")  # a folder: exit 2 before the searches
    except ValueError as exc:
        ap.error(str(exc))
    rows, shown = [], []
    for seed in seeds:
        checker = search_checker(seed, args.preset)
        res, _, _ = base_search(seed, args.preset)
        path = res.tree.pos[res.path] if res.success else np.zeros((0, 4, 2))
        learned, info = learned_pool(model, checker, args.pool, seed)
        heur = visibility_pool(checker, args.pool, seed)
        cover = [median_coverage(path, p) if len(path) else np.nan for p in (learned, heur)]
        rows.append((info["kept"] / args.pool, cover[0], len(heur) / args.pool, cover[1]))
        print(f"seed {seed}: learned valid {rows[-1][0]:.2f}, coverage {rows[-1][1]:.2f} m; "
              f"visibility valid {rows[-1][2]:.2f}, coverage {rows[-1][3]:.2f} m")
        if len(shown) < 4:
            shown.append((seed, checker, path, learned, heur))
    med = [statistics.median(r[k] for r in rows) for k in range(4)]
    print(f"median over {len(rows)} scenarios: learned valid {med[0]:.2f}, coverage "
          f"{med[1]:.2f} m; visibility valid {med[2]:.2f}, coverage {med[3]:.2f} m")
    if args.out is not None:
        _figure(shown, args.out)
        print(f"figure: {args.out}")


def _figure(shown: list, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mcdpr_gym.io import atomic_target

    fig, axes = plt.subplots(len(shown), 2, figsize=(10, 4 * len(shown)), squeeze=False)
    colours = ("tab:blue", "tab:orange", "tab:green", "tab:red")
    for row, (seed, checker, path, learned, heur) in zip(axes, shown, strict=True):
        scn = checker.scenario
        for ax, pool, name in ((row[0], learned, "learned"), (row[1], heur, "visibility")):
            for x, y, r, _ in np.asarray(scn.obstacles):
                ax.add_patch(plt.Circle((x, y), r, color="0.4"))
            for j in range(4):
                ax.scatter(pool[:, j, 0], pool[:, j, 1], s=3, alpha=0.35, color=colours[j])
                if len(path):
                    ax.plot(path[:, j, 0], path[:, j, 1], color="k", lw=1)
            ax.set_xlim(scn.arena[0], scn.arena[2])
            ax.set_ylim(scn.arena[1], scn.arena[3])
            ax.set_aspect("equal")
            ax.set_title(f"seed {seed}: {name} proposals ({len(pool)} valid), "
                         "black: the plain search's path", fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_target(out) as tmp:
        fig.savefig(tmp, dpi=90, format="png")
    plt.close(fig)


if __name__ == "__main__":
    main()
