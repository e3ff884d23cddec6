# ruff: noqa  (an exploratory script, kept as it ran; see README.md)
"""DART rollouts of the cautious Markov teacher at level 2, saved in chunks of 25 scenarios.

python collect.py FIRST LAST OUTDIR   (seeds FIRST..LAST-1; one npz per chunk: obs, actions,
seed, step, ok_seeds).  Teacher: resync 0.005, lookahead 0.5, clearance 0.1, cable_slack 0.08,
candidates 4; executed actions get N(0, 0.1) noise (labels clean)."""
import sys, time, os, numpy as np
import gymnasium as gym
import mcdpr_gym  # noqa
from agents.dagger import PlanLabeller, expert_generator
a, b, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
KW = dict(resync=0.005, lookahead=0.5, clearance=0.1, cable_slack=0.08, candidates=4)
SIG = 0.1
os.makedirs(out, exist_ok=True)
env = gym.make("mcdpr_gym/MCDPRKinematic-v0", difficulty=2, max_episode_steps=2000)
t0 = time.time()
for c0 in range(a, b, 25):
    path = f"{out}/chunk_{c0:06d}.npz"
    if os.path.exists(path):
        continue
    O, A, S, T, ok = [], [], [], [], []
    for seed in range(c0, min(c0 + 25, b)):
        rng = np.random.default_rng([7, seed])
        obs, _ = env.reset(seed=seed, options={"scenario_seed": seed}); u = env.unwrapped
        lab = PlanLabeller(**KW); lab.reset(u.scenario, u.active_preset, u.config, expert_generator(0, seed))
        k = 0
        while True:
            e = lab.label(u.state); O.append(obs); A.append(e); S.append(seed); T.append(k); k += 1
            obs, r, te, tr, info = env.step(np.clip(e + SIG * rng.standard_normal(11), -1, 1).astype(np.float32))
            if te or tr: break
        end = info["termination"] or "time limit"
        if end == "success": ok.append(seed)
        print(seed, end, k, round(time.time() - t0), flush=True)
    np.savez(path + ".tmp.npz", obs=np.array(O, np.float32), actions=np.array(A, np.float32),
             seed=np.array(S), step=np.array(T), ok_seeds=np.array(ok))
    os.replace(path + ".tmp.npz", path)
