"""What the learned sampler's decoder draws: the fraction of its samples whose four bases are
collision-free (eq. 2, eq. 3 and the arena, :meth:`planners.validity.Checker.state_violations`)
and their median distance to the straight start→goal line of each base [m], against the uniform
sampler of the base workspace, on training scenarios and on held-out ones.

    python scripts/check_learned_sampler.py --model checkpoints/sampler_cvae.pt \\
        --train-seeds 0-49 --test-seeds 100000-100049

A decoder that generalises gives held-out figures close to the training ones.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import numpy as np

from agents.learned_sampler import CVAE, POOL, LearnedSampler
from mcdpr_gym.scenario import Scenario, scenario_from_seed
from planners.cli import parse_seeds
from planners.validity import Checker


def line_distance(M: np.ndarray, scn: Scenario) -> float:
    """Median over samples and bases of the distance [m] from a base of ``M (N, 4, 2)`` to the
    segment from its start to its goal."""
    a = np.asarray(scn.bases_start, dtype=float)[:, :2]
    b = np.asarray(scn.bases_goal, dtype=float)
    ab = b - a
    t = np.clip(np.sum((M - a) * ab, axis=-1) / np.maximum(np.sum(ab * ab, axis=-1), 1e-12), 0, 1)
    return float(np.median(np.linalg.norm(M - (a + t[..., None] * ab), axis=-1)))


def figures(checker: Checker, samples: np.ndarray) -> tuple[float, float]:
    """(collision-free fraction, median distance to the start→goal lines [m]) of ``samples``
    ``(N, 4, 2)`` in the scenario of ``checker``."""
    free = np.mean([not checker.state_violations(M).any() for M in samples])
    return float(free), line_distance(samples, checker.scenario)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default="checkpoints/sampler_cvae.pt", help="a saved CVAE")
    ap.add_argument("--train-seeds", default="0-49", help="scenarios the CVAE was trained on")
    ap.add_argument("--test-seeds", default="100000-100049", help="held-out scenarios")
    ap.add_argument("--seed", type=int, default=0, help="seed of the uniform samples")
    args = ap.parse_args()
    if not Path(args.model).is_file():
        ap.error(f"--model {args.model}: no such file")
    model = CVAE.load(args.model)
    rng = np.random.default_rng(args.seed)
    print(f"{POOL} samples a scenario; medians over scenarios\n")
    print("| scenarios | n | decoder: collision-free | uniform: collision-free "
          "| decoder: to start→goal [m] | uniform: to start→goal [m] |")
    print("|---|---:|---:|---:|---:|---:|")
    for label, seeds in (("training", parse_seeds(args.train_seeds)),
                         ("held-out", parse_seeds(args.test_seeds))):
        rows = []
        for s in seeds:
            scn = scenario_from_seed(s)
            pool = LearnedSampler(model, scn, lam=1.0).pool()
            checker = Checker(scn, scn.resolve())
            uni = rng.uniform(checker.lower, checker.upper, size=(POOL, 4, 2))
            rows.append(figures(checker, pool) + figures(checker, uni))
        med = [statistics.median(r[k] for r in rows) for k in range(4)]
        print(f"| {label} | {len(seeds)} | {med[0]:.2f} | {med[2]:.2f} | {med[1]:.2f} "
              f"| {med[3]:.2f} |")


if __name__ == "__main__":
    main()
