# ruff: noqa  (an exploratory script, kept as it ran; see README.md)
"""collect.py's teacher, R noisy rollouts per scenario (noise seeds [7, seed, rep]; the same
plans per scenario): python collect_rep.py FIRST LAST R OUT.npz"""
import sys, time, numpy as np
import gymnasium as gym
import mcdpr_gym  # noqa
from agents.dagger import PlanLabeller, expert_generator
a, b, R, out = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3]), sys.argv[4]
KW = dict(resync=0.005, lookahead=0.5, clearance=0.1, cable_slack=0.08, candidates=4)
env = gym.make("mcdpr_gym/MCDPRKinematic-v0", difficulty=2, max_episode_steps=2000)
O, A, S, T, ok = [], [], [], [], []; t0 = time.time()
for seed in range(a, b):
    for rep in range(R):
        rng = np.random.default_rng([7, seed, rep])
        obs, _ = env.reset(seed=seed, options={"scenario_seed": seed}); u = env.unwrapped
        lab = PlanLabeller(**KW); lab.reset(u.scenario, u.active_preset, u.config, expert_generator(0, seed))
        k = 0
        while True:
            e = lab.label(u.state); O.append(obs); A.append(e); S.append(seed); T.append(k); k += 1
            obs, r, te, tr, info = env.step(np.clip(e + 0.1 * rng.standard_normal(11), -1, 1).astype(np.float32))
            if te or tr: break
        print(seed, rep, info["termination"] or "time limit", k, round(time.time() - t0), flush=True)
        if (info["termination"] or "") == "success": ok.append(seed)
np.savez(out, obs=np.array(O, np.float32), actions=np.array(A, np.float32), seed=np.array(S), step=np.array(T), ok_seeds=np.unique(ok))
