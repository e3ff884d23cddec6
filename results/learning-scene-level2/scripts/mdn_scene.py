# ruff: noqa  (an exploratory script, kept as it ran; see README.md)
"""MDN (agents.mdn) on collect.py's chunks with the scene (+ route) block; encodings cached per
chunk (runs/scene/enc/); held-out NLL and the MSE of the mode action on the last --holdout
scenarios, then the policy alone on training, held-out and validation seeds.

python mdn_scene.py --data 'runs/scene/dart/chunk_*.npz' --route --components 5 --epochs 20 \
    --eval 50000:50010 --out runs/scene/mdn.pt"""
import argparse, glob, os, time, numpy as np, torch
from collections import Counter
torch.set_num_threads(1)
import gymnasium as gym
import mcdpr_gym  # noqa
from agents.mdn import train_mdn, save_mdn, mdn_policy
from agents.scene import scene_block, route_block, scenario_guide
p = argparse.ArgumentParser()
p.add_argument("--data", required=True); p.add_argument("--route", action="store_true")
p.add_argument("--net", default="256,256"); p.add_argument("--components", type=int, default=5)
p.add_argument("--epochs", type=int, default=20); p.add_argument("--lr", type=float, default=1e-3)
p.add_argument("--holdout", type=int, default=30); p.add_argument("--eval", default="50000:50010")
p.add_argument("--out", default=None)
p.add_argument("--min-step", type=int, default=0, help="drop the rows of earlier steps (step 0: the teacher's label at the start is ~0)")
args = p.parse_args()
env = gym.make("mcdpr_gym/MCDPRKinematic-v0", difficulty=2, max_episode_steps=2000)
os.makedirs("runs/scene/enc", exist_ok=True)
X, Y, S = [], [], []
t0 = time.time()
for f in sorted(glob.glob(args.data)):
    d = np.load(f); keep = np.isin(d["seed"], d["ok_seeds"]) & (d["step"] >= args.min_step)
    cache = f"runs/scene/enc/{os.path.basename(f)[:-4]}_{'route' if args.route else 'scene'}.npy"
    if os.path.exists(cache):
        enc = np.load(cache)
    else:
        enc = np.zeros((len(d["obs"]), 0), np.float32); rows = []
        for s in np.unique(d["seed"]):
            env.reset(seed=int(s), options={"scenario_seed": int(s)}); scn = env.unwrapped.scenario; g = scenario_guide(scn)
            for o in d["obs"][d["seed"] == s]:
                parts = [scene_block(o, scn.obstacles, scn.target_obstacle)]
                if args.route: parts.append(route_block(o, g))
                rows.append(np.concatenate(parts))
        enc = np.stack(rows); np.save(cache, enc)
    X.append(np.concatenate([d["obs"], enc], 1)[keep]); Y.append(d["actions"][keep]); S.append(d["seed"][keep])
X, Y, S = np.concatenate(X), np.concatenate(Y), np.concatenate(S)
us = np.unique(S); hold = np.isin(S, us[-args.holdout:]); tr = ~hold
print("encoded", round(time.time() - t0), "s; scenarios", len(us), "rows train", int(tr.sum()), "holdout", int(hold.sum()), flush=True)
h = [int(x) for x in args.net.split(",")]
res = None; t0 = time.time()
for e in range(0, args.epochs, 5):
    n = min(5, args.epochs - e)
    res = train_mdn(X[tr], Y[tr], hidden=h, components=args.components, epochs=n, lr=args.lr, seed=e, route=args.route, model=None if res is None else res.model)
    with torch.no_grad():
        xh = torch.as_tensor(X[hold]); nll = res.model.nll(xh, torch.as_tensor(Y[hold])).item()
        mse = float(((res.model.mode_action(xh).numpy() - Y[hold]) ** 2).mean())
    print("epoch", e + n, "train nll", round(res.losses[-1], 3), "holdout nll", round(nll, 3), "holdout mode mse", round(mse, 5), round(time.time() - t0), "s", flush=True)
if args.out: save_mdn(res, args.out)
pol = mdn_policy(res, env)
def run(seeds):
    out = []
    for s in seeds:
        o, _ = env.reset(seed=s, options={"scenario_seed": s}); u = env.unwrapped; scn = u.scenario
        d0 = np.linalg.norm(scn.bases_start[:, :2] - scn.bases_goal, axis=1).mean(); k = 0
        while True:
            o, r, te, trn, info = env.step(pol(o)); k += 1
            if te or trn: break
        d = np.linalg.norm(u.state["bases"][:, :2] - scn.bases_goal, axis=1).mean()
        out.append((s, info["termination"] or "time limit", k, round(float(1 - d / d0), 2)))
    return out
a, b = map(int, args.eval.split(":"))
for name, seeds in (("train", [int(s) for s in us[:5]]), ("holdout", [int(s) for s in us[-5:]]), ("val", range(a, b))):
    r = run(seeds); print(name, dict(Counter(x[1] for x in r)), "mean steps", np.mean([x[2] for x in r]), "mean progress", round(float(np.mean([x[3] for x in r])), 3), r, flush=True)
