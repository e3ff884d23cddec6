# ruff: noqa  (an exploratory script, kept as it ran; see README.md)
"""BC variants on the expert npz: standardised inputs, velocities dropped, net size; eval alone."""
import argparse, time, json, numpy as np, torch
from collections import Counter
torch.set_num_threads(1)
import gymnasium as gym
import mcdpr_gym  # noqa
p = argparse.ArgumentParser()
p.add_argument("--data", nargs="+"); p.add_argument("--norm", action="store_true")
p.add_argument("--drop-vel", action="store_true"); p.add_argument("--net", default="256,256")
p.add_argument("--epochs", type=int, default=20); p.add_argument("--eval", default="50000:50020")
p.add_argument("--train-eval", default="0:10"); p.add_argument("--save", default=None)
args = p.parse_args()
VEL = [14 * j + k for j in range(4) for k in (4, 5)] + [59, 60, 61]
D = [np.load(f) for f in args.data]
M = [np.isin(d["seed"], d["ok_seeds"]) if "ok_seeds" in d and "seed" in d else np.ones(len(d["obs"]), bool) for d in D]
X = np.concatenate([d["obs"][m] for d, m in zip(D, M)]); Y = np.concatenate([d["actions"][m] for d, m in zip(D, M)]); print("rows", len(X))
keep = np.ones(X.shape[1], bool)
if args.drop_vel: keep[VEL] = False
mu = X.mean(0) if args.norm else np.zeros(X.shape[1]); sd = X.std(0) + 1e-3 if args.norm else np.ones(X.shape[1])
torch.manual_seed(0)
h = [int(x) for x in args.net.split(",")]; layers = []; n = int(keep.sum())
for w in h: layers += [torch.nn.Linear(n, w), torch.nn.Tanh()]; n = w
net = torch.nn.Sequential(*layers, torch.nn.Linear(n, 11))
def f(x): return net(((torch.as_tensor(x) - torch.as_tensor(mu, dtype=torch.float32)) / torch.as_tensor(sd, dtype=torch.float32))[..., torch.as_tensor(keep)])
opt = torch.optim.Adam(net.parameters(), 1e-3); rng = np.random.default_rng(0)
Xt, Yt = torch.as_tensor(X), torch.as_tensor(Y); t0 = time.time()
for e in range(args.epochs):
    o = rng.permutation(len(X)); tot = 0
    for k in range(0, len(X), 256):
        i = torch.as_tensor(o[k:k + 256]); loss = ((f(Xt[i]) - Yt[i]) ** 2).mean()
        opt.zero_grad(); loss.backward(); opt.step(); tot += loss.item() * len(i)
    if e % 5 == 4 or e == args.epochs - 1: print("epoch", e, tot / len(X), round(time.time() - t0), flush=True)
env = gym.make("mcdpr_gym/MCDPRKinematic-v0", difficulty=2, max_episode_steps=2000)
def run(seeds):
    ends, steps, prog = [], [], []
    for s in seeds:
        obs, _ = env.reset(seed=s, options={"scenario_seed": s}); u = env.unwrapped
        d0 = np.linalg.norm(u.scenario.bases_start[:, :2] - u.scenario.bases_goal, axis=1).mean(); k = 0
        while True:
            with torch.no_grad(): a = f(obs[None])[0].numpy()
            obs, r, te, tr, info = env.step(np.clip(a, -1, 1)); k += 1
            if te or tr: break
        d = np.linalg.norm(u.state["bases"][:, :2] - u.scenario.bases_goal, axis=1).mean()
        ends.append(info["termination"] or "time limit"); steps.append(k); prog.append(1 - d / d0)
    return dict(Counter(ends)), float(np.mean(steps)), float(np.mean(prog))
for name, rg in (("train", args.train_eval), ("val", args.eval)):
    a, b = map(int, rg.split(":")); print(name, *run(range(a, b)), flush=True)
if args.save: torch.save({"net": net.state_dict(), "mu": mu, "sd": sd, "keep": keep, "h": h}, args.save)
