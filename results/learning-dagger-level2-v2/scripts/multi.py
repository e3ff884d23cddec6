# ruff: noqa  (an exploratory script, kept as it ran; see README.md)
"""Expert label multimodality: the expert's own rollouts on a scenario with different plan seeds."""
import sys, numpy as np, torch
torch.set_num_threads(1)
import gymnasium as gym
import mcdpr_gym  # noqa
from agents.dagger import PlanLabeller, rollout
env = gym.make("mcdpr_gym/MCDPRKinematic-v0", difficulty=2, max_episode_steps=2000)
for seed in [int(s) for s in sys.argv[1].split(",")]:
    trajs = []
    for ps in range(3):
        lab = PlanLabeller()
        ep = rollout(env, lab, None, 1.0, np.random.default_rng(0), seed, np.random.default_rng([ps, seed]))
        A = ep["actions"]
        # base centroid path: from obs x,y of each base (per base 6+2+6 = 14 dims)
        xy = ep["obs"][:, [0, 1]]
        trajs.append(xy)
        zero = np.mean(np.abs(A[:, :8]).max(1) < 0.02)
        dA = np.abs(np.diff(A, axis=0)).max(1)
        print(seed, ps, len(A), ep["termination"], "steps with bases idle %.2f" % zero,
              "ee-only-moving %.2f" % np.mean((np.abs(A[:, :8]).max(1) < 0.02) & (np.abs(A[:, 8:]).max(1) > 0.02)),
              "big jumps(>0.5) %d" % int((dA > 0.5).sum()), "plans", lab.stats.plans)
    # lateral offset of base 0 at mid-x between plans
    n = min(len(t) for t in trajs)
    for k in (n // 4, n // 2):
        print("   step", k, "base0 y per plan seed:", [round(float(t[k, 1]), 2) for t in trajs], "x:", [round(float(t[k, 0]), 2) for t in trajs])
