# ruff: noqa  (an exploratory script, kept as it ran; see README.md)
"""A saved MDN alone on validation seeds, acting with the component that best explains its
previous action (log w_k + log N(a_prev; mu_k, TAU)), instead of the most probable one; the
first step takes the most probable.  python mdn_sticky.py runs/scene/mdn_route.pt 50000:50010 0.1"""
import sys, numpy as np, torch
from collections import Counter
torch.set_num_threads(1)
import gymnasium as gym
import mcdpr_gym  # noqa
from agents.mdn import load_mdn
from agents.scene import scene_block, route_block, scenario_guide
res = load_mdn(sys.argv[1]); a, b = map(int, sys.argv[2].split(":")); TAU = float(sys.argv[3])
env = gym.make("mcdpr_gym/MCDPRKinematic-v0", difficulty=2, max_episode_steps=2000)
out = []
for s in range(a, b):
    o, _ = env.reset(seed=s, options={"scenario_seed": s}); u = env.unwrapped; scn = u.scenario; g = scenario_guide(scn)
    d0 = np.linalg.norm(scn.bases_start[:, :2] - scn.bases_goal, axis=1).mean(); k = 0; prev = None
    while True:
        parts = [o, scene_block(o, scn.obstacles, scn.target_obstacle)] + ([route_block(o, g)] if res.route else [])
        with torch.no_grad():
            logw, mu, _ = res.model(torch.as_tensor(np.concatenate(parts)[None]))
        logw, mu = logw[0].numpy(), mu[0].numpy()
        score = logw if prev is None else logw - ((mu - prev) ** 2).sum(-1) / (2 * TAU ** 2)
        act = np.clip(mu[int(np.argmax(score))], -1, 1); prev = act
        o, r, te, tr, info = env.step(act.astype(np.float32)); k += 1
        if te or tr: break
    d = np.linalg.norm(u.state["bases"][:, :2] - scn.bases_goal, axis=1).mean()
    out.append((s, info["termination"] or "time limit", k, round(float(1 - d / d0), 2)))
print(dict(Counter(x[1] for x in out)), "mean steps", np.mean([x[2] for x in out]), "mean progress", round(float(np.mean([x[3] for x in out])), 3), out, flush=True)
