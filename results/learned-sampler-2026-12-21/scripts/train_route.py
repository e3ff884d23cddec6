# ruff: noqa
"""The route model of results/learned-sampler-2026-12-21/paper-route, as it was trained:
the paths collected in runs/sampler-data (6 557 searches, stopped), 3 % of the scenes held back."""
import time, torch
torch.set_num_threads(1)
from agents.sampler_data import build_dataset
from agents.learned_sampler import load_dataset, train_model, split, save_model
p = build_dataset(list(range(11000)), "runs/sampler-data", command="python -c \"from agents.sampler_data import collect_paths, build_dataset; s = list(range(11000)); collect_paths(s, 'runs/sampler-data', jobs=1); build_dataset(s, 'runs/sampler-data')\" (stopped after 6557 searches)")
data = load_dataset(p)
train, val = split(data, 0.03, 0)
print(len(data.seeds), "scenes", len(data.x), "configurations", len(train), "training scenes", flush=True)
t0 = time.perf_counter()
m, losses = train_model(data, train, "route", epochs=12, batch_size=1024, per_scene=16, seed=0, progress=True)
print("train_s", time.perf_counter() - t0, "loss", losses[0], losses[-1], flush=True)
save_model(m, "runs/sampler_route.pt", {"dataset": str(p), "scenes": len(data.seeds), "training_scenes": len(train), "epochs": 12, "per_scene": 16, "batch_size": 1024, "loss_first": losses[0], "loss_last": losses[-1]})
print("saved")
