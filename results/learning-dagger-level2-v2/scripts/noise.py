# ruff: noqa  (an exploratory script, kept as it ran; see README.md)
"""Expert robustness: open-loop replay of the expert's actions with noise, and the closed-loop expert with noise."""
import numpy as np, torch
torch.set_num_threads(1)
import gymnasium as gym
import mcdpr_gym  # noqa
from agents.dagger import PlanLabeller, expert_generator
env = gym.make("mcdpr_gym/MCDPRKinematic-v0", difficulty=2, max_episode_steps=2000)
d = np.load("runs/diag/expert_0_300.npz")
for seed in (0, 1, 2, 3):
    A = d["actions"][d["seed"] == seed]
    for sig in (0.0, 0.01, 0.03):
        rng = np.random.default_rng(1)
        obs, _ = env.reset(seed=seed, options={"scenario_seed": seed}); k = 0; mins = {}
        for a in A:
            obs, r, te, tr, info = env.step(np.clip(a + sig * rng.standard_normal(11), -1, 1)); k += 1
            for n, v in info["margins"].items(): mins[n] = min(mins.get(n, 9), v)
            if te or tr: break
        open_end = (info["termination"] or "ran out", k)
        # closed loop expert with the same noise
        obs, _ = env.reset(seed=seed, options={"scenario_seed": seed}); u = env.unwrapped
        lab = PlanLabeller(); lab.reset(u.scenario, u.active_preset, u.config, expert_generator(0, seed)); k = 0
        while True:
            a = lab.label(u.state)
            obs, r, te, tr, info = env.step(np.clip(a + sig * rng.standard_normal(11), -1, 1)); k += 1
            if te or tr: break
        print(seed, len(A), "sigma", sig, "open-loop", open_end, "closed-loop", info["termination"], k,
              "expert min margins" if sig == 0 else "", {n: round(v, 3) for n, v in mins.items()} if sig == 0 else "", flush=True)
