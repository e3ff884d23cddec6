# ruff: noqa  (an exploratory script, kept as it ran; see README.md)
import sys, numpy as np, torch
torch.set_num_threads(1)
import gymnasium as gym
import mcdpr_gym  # noqa
from stable_baselines3 import PPO
from agents.dagger import PlanLabeller, expert_generator
env = gym.make("mcdpr_gym/MCDPRKinematic-v0", difficulty=2, max_episode_steps=2000)
model = PPO.load(sys.argv[1], device="cpu"); seed = int(sys.argv[2])
obs, _ = env.reset(seed=seed, options={"scenario_seed": seed}); u = env.unwrapped
lab = PlanLabeller(); lab.reset(u.scenario, u.active_preset, u.config, expert_generator(0, seed))
np.set_printoptions(precision=2, suppress=True, linewidth=200)
k = 0
while True:
    e = lab.label(u.state); a = model.predict(obs, deterministic=True)[0]
    if k % 6 == 0: print(k, "L", np.clip(a,-1,1), "\n   E", e, "gam", obs[-2:], "ee", u.state["ee"])
    obs, r, term, trunc, info = env.step(a); k += 1
    if term or trunc: print(k, info["termination"], obs[-2:]); break
