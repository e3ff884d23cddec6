"""Train the learned RRT sampler's candidate models on the dataset of agents/sampler_data.py,
choose one by measurement on a validation split of scenes, and save it.

Every candidate (``--models``, e.g. ``flow,cvae``) is trained on the same training scenes and
measured on the held-back validation scenes (never seen in training) by what the planner needs
of a proposal distribution, with ``--val-draws`` draws per scene:

* ``valid``: the share of draws whose four bases satisfy eq. 2, eq. 3 and the arena;
* ``coverage_m``: over the validation paths' configurations, the median distance [m] (RMS over
  the four bases) to the nearest valid draw: how close the proposals come to where the
  search had to go.

* ``median_checks`` and ``median_cpu_s`` of the base search with the model's pool mixed in at
  ``--val-lambda``, on ``--val-searches`` validation scenes (CPU time including inference), beside
  the plain search's (``lambda0_*``): what the model is for.

Every candidate is saved beside ``--out`` (``OUT-KIND.pt``); the one with the least median CPU
time of the search is also saved to ``--out`` with its measurements, and the table of all
candidates goes to ``--report`` (JSON).

    python scripts/train_learned_sampler.py --dataset runs/sampler-data/dataset.npz \\
        --models flow,cvae --epochs 30 --out checkpoints/sampler_flow.pt \\
        --report results/learned-sampler/validation.json
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from agents.learned_sampler import (
    MODELS,
    coverage,
    draw,
    load_dataset,
    save_model,
    split,
    train_model,
)
from mcdpr_gym.cli import float_in, int_at_least, script_parser
from mcdpr_gym.io import write_json_atomic


def validate(model, data, scenes: np.ndarray, draws: int, seed: int = 0) -> dict[str, float]:
    """``valid`` share and median ``coverage_m`` [m] of ``model`` on ``scenes``."""
    from agents.sampler_data import search_checker
    from planners.visibility import reject_invalid

    valid, dists = [], []
    for s in scenes:
        chk = search_checker(int(data.seeds[s]), "paper")
        scn = chk.scenario
        lo = np.asarray(scn.arena[:2], dtype=float)
        size = np.asarray(scn.arena[2:], dtype=float) - lo
        raw = draw(model, data.obs[s], data.ends[s], draws, seed + int(s))
        M = np.clip(lo + raw.reshape(-1, 4, 2) * size, chk.lower, chk.upper)
        ok = reject_invalid(chk, M)
        valid.append(len(ok) / draws)
        path = lo + data.x[data.offsets[s]: data.offsets[s + 1]].reshape(-1, 4, 2) * size
        if len(ok):
            dists.append(coverage(path, ok))
    return {"valid": float(np.mean(valid)),
            "coverage_m": float(np.median(np.concatenate(dists))) if dists else float("inf")}


def searches(model, data, scenes: np.ndarray, lam: float) -> dict[str, float]:
    """Median checks and CPU time [s] of the base search on ``scenes`` with the model's pool at
    ``lam``, and of the plain search, and both success rates."""
    from agents.sampler_data import held_out_search

    out: dict[str, float] = {}
    for name, lam_ in (("", lam), ("lambda0_", 0.0)):
        rows = [held_out_search(int(data.seeds[s]), "paper", "learned", lam_, model)
                for s in scenes]
        out[f"{name}success"] = float(np.mean([r["success"] for r in rows]))
        out[f"{name}median_checks"] = float(np.median([r["checks"] for r in rows]))
        out[f"{name}median_cpu_s"] = float(np.median([r["cpu_s"] for r in rows]))
    return out


def main() -> None:
    ap = script_parser(__doc__)
    ap.add_argument("--dataset", type=Path, required=True, help="dataset.npz of sampler_data")
    ap.add_argument("--models", default="flow,cvae", help=f"candidates, of {', '.join(MODELS)}")
    ap.add_argument("--epochs", type=int_at_least(1), default=30, help="passes over the dataset")
    ap.add_argument("--batch-size", type=int_at_least(1), default=512, help="minibatch size")
    ap.add_argument("--lr", type=float_in(0.0, lo_open=True), default=1e-3,
                    help="Adam's learning rate")
    ap.add_argument("--val-share", type=float_in(0.0, 1.0, lo_open=True), default=0.05,
                    help="scenes held back")
    ap.add_argument("--val-scenes", type=int_at_least(1), default=200, help="of those, measured")
    ap.add_argument("--val-draws", type=int_at_least(1), default=512,
                    help="draws per validation scene")
    ap.add_argument("--per-scene", type=int_at_least(1), default=16,
                    help="configurations drawn per scene per epoch")
    ap.add_argument("--val-searches", type=int_at_least(1), default=60,
                    help="validation scenes searched with each model")
    ap.add_argument("--val-lambda", type=float_in(0.0, 1.0), default=0.5,
                    help="mixing weight of the validation searches")
    ap.add_argument("--seed", type=int_at_least(0), default=0,
                    help="seed of the split, the weights and the batches")
    ap.add_argument("--out", type=Path, required=True, help="the chosen model (.pt)")
    ap.add_argument("--report", type=Path, required=True, help="the candidates' table (JSON)")
    args = ap.parse_args()
    kinds = args.models.split(",")
    for k in kinds:
        if k not in MODELS:
            ap.error(f"--models: {k!r} is not one of {', '.join(MODELS)}")
    if not args.dataset.is_file():
        ap.error(f"--dataset {args.dataset}: no such file")
    import torch

    torch.set_num_threads(1)  # small networks: threads cost more than they give here
    try:
        data = load_dataset(args.dataset)
    except (OSError, KeyError, ValueError) as exc:
        ap.error(f"--dataset {args.dataset}: not a dataset.npz of agents/sampler_data.py "
                 f"({type(exc).__name__}: {exc})")
    train, val = split(data, args.val_share, args.seed)
    print(f"dataset: {len(data.seeds)} scenes, {len(data.x)} configurations; "
          f"{len(train)} training scenes, {len(val)} validation scenes")
    rows, models = [], {}
    for kind in kinds:
        t0 = time.perf_counter()
        model, losses = train_model(data, train, kind, epochs=args.epochs,
                                    batch_size=args.batch_size, lr=args.lr, seed=args.seed,
                                    per_scene=args.per_scene, progress=True)
        train_s = time.perf_counter() - t0
        m = validate(model, data, val[: args.val_scenes], args.val_draws, args.seed)
        m.update(searches(model, data, val[: args.val_searches], args.val_lambda))
        rows.append({"model": kind, **model.config, "epochs": args.epochs,
                     "loss_first": losses[0], "loss_last": losses[-1], "train_s": train_s, **m})
        models[kind] = model
        save_model(model, args.out.with_name(f"{args.out.stem}-{kind}{args.out.suffix}"),
                   {"dataset": str(args.dataset), **rows[-1]})
        print(rows[-1])
    best = min(rows, key=lambda r: (r["median_cpu_s"], r["median_checks"]))
    meta = {"chosen_by": "least median CPU time of the validation searches",
            "dataset": str(args.dataset), "training_scenes": len(train),
            "configurations": len(data.x), **best}
    save_model(models[best["model"]], args.out, meta)
    write_json_atomic(args.report, {"candidates": rows, "chosen": best["model"],
                                    "command": "python scripts/train_learned_sampler.py "
                                               f"--dataset {args.dataset} --models {args.models} "
                                               f"--epochs {args.epochs} --out {args.out}"})
    print(f"chosen: {best['model']} -> {args.out}")


if __name__ == "__main__":
    main()
