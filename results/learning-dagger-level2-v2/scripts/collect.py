# ruff: noqa  (an exploratory script, kept as it ran; see README.md)
"""Expert rollouts (the PlanLabeller's own) on level-2 seeds a..b into an npz."""
import sys, time, numpy as np, torch
torch.set_num_threads(1)
import gymnasium as gym
import mcdpr_gym  # noqa
from agents.dagger import PlanLabeller, rollout, expert_generator
a, b, out = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
env = gym.make("mcdpr_gym/MCDPRKinematic-v0", difficulty=2, max_episode_steps=2000)
O, A, S, K, ok = [], [], [], [], []
t0 = time.time()
for seed in range(a, b):
    lab = PlanLabeller()
    ep = rollout(env, lab, None, 1.0, np.random.default_rng(0), seed, expert_generator(0, seed))
    n = len(ep["obs"]); O.append(ep["obs"]); A.append(ep["actions"]); S.append(np.full(n, seed)); K.append(np.arange(n))
    ok.append(ep["termination"] == "success")
    if seed % 20 == 0: print(seed, n, ep["termination"], round(time.time() - t0), flush=True)
np.savez(out, obs=np.concatenate(O), actions=np.concatenate(A), seed=np.concatenate(S), step=np.concatenate(K),
         ok_seeds=np.array([s for s, o in zip(range(a, b), ok) if o]))
print("done", sum(ok), len(ok), round(time.time() - t0))
