"""Learning curves of an ``mcdpr train`` run from its TensorBoard log: the training success rate
and episode return against env steps and against wall-clock time, with the curriculum's level.

Reads ``RUN/tb/*/events.*`` (the run folder ``mcdpr train`` writes, also while it is still
training) and writes one PNG of four panels: success rate (SB3's ``rollout/success_rate``, over
the last 100 finished training episodes) and mean return (``rollout/ep_rew_mean``) against env
steps, and the same against wall-clock hours; the level (``curriculum/difficulty``) is drawn
where the run has a curriculum. Prints where each level began and the last values.

    python scripts/plot_training.py runs/ppo/RUN_FOLDER --out curve.png
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from mcdpr_gym.cli import script_parser
from mcdpr_gym.io import atomic_target, check_output_file

TAGS = {"success": "rollout/success_rate", "return": "rollout/ep_rew_mean",
        "level": "curriculum/difficulty"}


def read_scalars(run: Path) -> dict[str, np.ndarray]:
    """``name → (n, 3)`` rows of (env steps, wall time since the first event [s], value) for
    :data:`TAGS` in the newest event file under ``run/tb``; ``ValueError`` naming ``run`` when
    there is none or it has no success or return scalars yet."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    files = sorted(run.glob("tb/*/events.out.tfevents.*"), key=lambda p: p.stat().st_mtime)
    if not files:
        raise ValueError(f"{run}: no TensorBoard events under tb/ (expected an mcdpr train run "
                         f"folder)")
    acc = EventAccumulator(str(files[-1]), size_guidance={"scalars": 0})
    acc.Reload()
    have = set(acc.Tags()["scalars"])
    out: dict[str, np.ndarray] = {}
    for name, tag in TAGS.items():
        if tag in have:
            out[name] = np.array([(e.step, e.wall_time, e.value) for e in acc.Scalars(tag)])
    if "success" not in out or "return" not in out:
        raise ValueError(f"{run}: {files[-1].name} has no {TAGS['success']} or "
                         f"{TAGS['return']} yet (no training episode has ended)")
    t0 = min(v[0, 1] for v in out.values())
    for v in out.values():
        v[:, 1] -= t0
    return out


def level_starts(level: np.ndarray) -> list[tuple[int, int]]:
    """``(level, first env step at it)`` for each change of the curriculum's level."""
    starts: list[tuple[int, int]] = []
    for step, _, value in level:
        if not starts or int(value) != starts[-1][0]:
            starts.append((int(value), int(step)))
    return starts


def plot(series: dict[str, np.ndarray], title: str, path: Path) -> Path:
    """The four panels, saved as PNG at ``path`` atomically."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharey="row")
    for col, (x, unit, scale) in enumerate(((0, "env steps [millions]", 1e-6),
                                            (1, "wall-clock time [h]", 1 / 3600))):
        for row, (name, label) in enumerate((("success", "training success rate"),
                                             ("return", "mean episode return"))):
            ax: Any = axes[row, col]
            s = series[name]
            ax.plot(s[:, x] * scale, s[:, 2], lw=1.2, color="C0")
            ax.set_xlabel(unit)
            if col == 0:
                ax.set_ylabel(label)
            ax.grid(True, alpha=0.3)
            if "level" in series:
                lv = series["level"]
                twin = ax.twinx()
                twin.step(lv[:, x] * scale, lv[:, 2], where="post", color="C3", lw=0.9, alpha=0.7)
                twin.set_ylim(-0.2, 3.2)
                twin.set_yticks(range(4))
                if col == 1:
                    twin.set_ylabel("difficulty (red)", color="C3")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    with atomic_target(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return path


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("run", type=Path, help="an mcdpr train run folder (with tb/)")
    ap.add_argument("--out", type=Path, required=True, help="PNG file to write")
    ap.add_argument("--title", default=None, help="figure title (default: the run's name)")
    args = ap.parse_args()
    try:
        check_output_file(args.out, "--out")
        series = read_scalars(args.run)
    except ValueError as exc:
        ap.error(str(exc))
    plot(series, args.title or args.run.name, args.out)
    s, r = series["success"], series["return"]
    if "level" in series:
        print("curriculum: " + ", ".join(f"level {lv} from {st:,} steps"
                                         for lv, st in level_starts(series["level"])))
    print(f"last: {int(s[-1, 0]):,} env steps after {s[-1, 1] / 3600:.2f} h; training success "
          f"{s[-1, 2]:.2f}, mean return {r[-1, 2]:.2f}; wrote {args.out}")


if __name__ == "__main__":
    main()
