# ruff: noqa  (an exploratory script, kept as it ran; see README.md)
"""DART: the expert's rollouts with Gaussian action noise sigma executed, clean labels stored."""
import sys, time, numpy as np, torch
torch.set_num_threads(1)
import gymnasium as gym
import mcdpr_gym  # noqa
from agents.dagger import PlanLabeller, expert_generator
a, b, sig, out = int(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
resync = float(sys.argv[5]) if len(sys.argv) > 5 else 0.05
import json; kw = json.loads(sys.argv[6]) if len(sys.argv) > 6 else {}
env = gym.make("mcdpr_gym/MCDPRKinematic-v0", difficulty=2, max_episode_steps=2000)
O, A, S, ends = [], [], [], []; MM = []
t0 = time.time(); rng = np.random.default_rng(7); plans = 0
SEEDS = [a] * b if "REPEAT" in __import__("os").environ else list(range(a, b))
for seed in SEEDS:
    obs, _ = env.reset(seed=seed, options={"scenario_seed": seed}); u = env.unwrapped
    lab = PlanLabeller(resync=resync, **kw); lab.reset(u.scenario, u.active_preset, u.config, expert_generator(0, seed))
    mm = {}
    while True:
        e = lab.label(u.state); O.append(obs); A.append(e); S.append(seed)
        obs, r, te, tr, info = env.step(np.clip(e + sig * rng.standard_normal(11), -1, 1).astype(np.float32))
        for n, v in info['margins'].items(): mm[n] = min(mm.get(n, 9), v)
        if te or tr: break
    MM.append(mm); ends.append(info["termination"] or "time limit"); plans += lab.stats.plans
    if seed % 50 == 0: print(seed, ends[-1], round(time.time() - t0), flush=True)
from collections import Counter
np.savez(out, obs=np.array(O, np.float32), actions=np.array(A, np.float32), seed=np.array(S), ok_seeds=np.array([s for s, e in zip(SEEDS, ends) if e == 'success']))
print("median min margins", {n: round(float(np.median([m[n] for m in MM])), 3) for n in MM[0]}); print("done", Counter(ends), "plans", plans, "retimes", lab.stats.retimes, "rows", len(O), round(time.time() - t0))
