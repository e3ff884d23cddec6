# ruff: noqa  (an exploratory script, kept as it ran; see README.md)
"""BC (agents.bc.train_bc, SB3 PPO MlpPolicy, standardised inputs) on collect.py's chunks, with
the env's observation only (--obs base) or with the scene block (--obs scene); held-out MSE on
the last --holdout scenarios of the data, then the policy alone on validation seeds.

python bc_scene.py --data 'runs/scene/dart/chunk_*.npz' --obs scene --epochs 20 --net 256,256 \
    --eval 50000:50010 --out runs/scene/bc_scene.zip"""
import argparse, glob, time, json, numpy as np, torch
from collections import Counter
torch.set_num_threads(1)
import gymnasium as gym
import mcdpr_gym  # noqa
from agents.bc import train_bc, make_model, standardizer_kwargs, save_bc
from agents.scene import SceneObservation, scene_blocks, scene_block, route_block, scenario_guide
p = argparse.ArgumentParser()
p.add_argument("--data", required=True); p.add_argument("--obs", choices=("base", "scene", "route"), default="scene")
p.add_argument("--net", default="256,256"); p.add_argument("--epochs", type=int, default=20)
p.add_argument("--batch-size", type=int, default=256); p.add_argument("--lr", type=float, default=1e-3)
p.add_argument("--holdout", type=int, default=50); p.add_argument("--eval", default="50000:50010")
p.add_argument("--max-seeds", type=int, default=None); p.add_argument("--out", default=None)
p.add_argument("--all-episodes", action="store_true", help="keep failed rollouts too")
args = p.parse_args()
files = sorted(glob.glob(args.data)); D = [np.load(f) for f in files]
obs = np.concatenate([d["obs"] for d in D]); act = np.concatenate([d["actions"] for d in D])
seed = np.concatenate([d["seed"] for d in D]); ok = np.concatenate([d["ok_seeds"] for d in D])
keep = np.ones(len(obs), bool) if args.all_episodes else np.isin(seed, ok)
useeds = np.unique(seed)
if args.max_seeds: useeds = useeds[:args.max_seeds]; keep &= np.isin(seed, useeds)
env = gym.make("mcdpr_gym/MCDPRKinematic-v0", difficulty=2, max_episode_steps=2000)
ROUTE = args.obs == "route"
def extra(o, scn, guide):
    parts = [scene_block(o, scn.obstacles, scn.target_obstacle)]
    if ROUTE: parts.append(route_block(o, guide))
    return np.concatenate(parts)
if args.obs != "base":
    penv = SceneObservation(env, route=ROUTE)
    t0 = time.time(); blocks = np.zeros((len(obs), penv.observation_space.shape[0] - obs.shape[1]), np.float32)
    for s in useeds:
        env.reset(seed=int(s), options={"scenario_seed": int(s)}); scn = env.unwrapped.scenario; g = scenario_guide(scn)
        m = np.flatnonzero((seed == s) & keep); blocks[m] = np.stack([extra(o, scn, g) for o in obs[m]]) if len(m) else blocks[m]
    obs = np.concatenate([obs, blocks], axis=1); print("encoded", round(time.time() - t0), "s", flush=True)
else:
    penv = env
hold = np.isin(seed, useeds[-args.holdout:]) & keep; tr = keep & ~hold
print("scenarios", len(useeds), "ok", int(np.isin(useeds, ok).sum()), "rows train", int(tr.sum()), "holdout", int(hold.sum()), flush=True)
net = [int(x) for x in args.net.split(",")]
kw = {"net_arch": net, **standardizer_kwargs(obs[tr])}
model = make_model("ppo", penv, 0, policy_kwargs=kw)
def mse(X, Y):
    with torch.no_grad():
        pa = model.policy.get_distribution(torch.as_tensor(X)).distribution.mean.numpy()
    return float(np.mean((np.clip(pa, -1, 1) - Y) ** 2))
t0 = time.time()
for e in range(0, args.epochs, 5):
    n = min(5, args.epochs - e)
    fit = train_bc(obs[tr], act[tr], penv, epochs=n, batch_size=args.batch_size, lr=args.lr, seed=e, model=model)
    print("epoch", e + n, "train", round(fit.losses[-1], 5), "holdout", round(mse(obs[hold], act[hold]), 5), round(time.time() - t0), "s", flush=True)
if args.out: save_bc(fit, args.out)
def run(seeds):
    res = []
    for s in seeds:
        o, _ = env.reset(seed=s, options={"scenario_seed": s}); u = env.unwrapped; scn = u.scenario; g = scenario_guide(scn)
        d0 = np.linalg.norm(scn.bases_start[:, :2] - scn.bases_goal, axis=1).mean(); k = 0
        while True:
            x = np.concatenate([o, extra(o, scn, g)]) if args.obs != "base" else o
            a = model.predict(x, deterministic=True)[0]
            o, r, te, trn, info = env.step(a); k += 1
            if te or trn: break
        d = np.linalg.norm(u.state["bases"][:, :2] - scn.bases_goal, axis=1).mean()
        res.append((s, info["termination"] or "time limit", k, round(1 - d / d0, 2)))
    return res
a, b = map(int, args.eval.split(":"))
for name, seeds in (("train", [int(s) for s in useeds[:5]]), ("holdout", [int(s) for s in useeds[-5:]]), ("val", range(a, b))):
    r = run(seeds); print(name, dict(Counter(x[1] for x in r)), "mean steps", np.mean([x[2] for x in r]), "mean progress", round(float(np.mean([x[3] for x in r])), 3), r, flush=True)
