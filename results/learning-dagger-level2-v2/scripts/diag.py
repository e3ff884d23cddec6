# ruff: noqa  (an exploratory script, kept as it ran; see README.md)
"""Roll dagger_level2 alone on level-2 validation seeds; also the expert labeller at each learner state."""
import json, sys, time
import numpy as np, torch
torch.set_num_threads(1)
import gymnasium as gym
import mcdpr_gym  # noqa
from stable_baselines3 import PPO
from agents.dagger import PlanLabeller, expert_generator

zipf = sys.argv[1]; seeds = [int(s) for s in sys.argv[2].split(",")]; label = len(sys.argv) > 3
env = gym.make("mcdpr_gym/MCDPRKinematic-v0", difficulty=2, max_episode_steps=2000)
model = PPO.load(zipf, device="cpu")
out = []
for seed in seeds:
    obs, _ = env.reset(seed=seed, options={"scenario_seed": seed})
    u = env.unwrapped
    lab = PlanLabeller() if label else None
    if lab: lab.reset(u.scenario, u.active_preset, u.config, expert_generator(0, seed))
    d0 = None; acts = []; errs = []; margins = []; t0 = time.time()
    while True:
        a = model.predict(obs, deterministic=True)[0]
        raw = model.policy.get_distribution(torch.as_tensor(obs[None])).distribution.mean[0].detach().numpy()
        acts.append(raw)
        if lab:
            e = lab.label(u.state); errs.append(np.abs(np.clip(raw, -1, 1) - e))
        obs, r, term, trunc, info = env.step(a)
        margins.append(info["margins"])
        if term or trunc: break
    acts = np.array(acts)
    st = u.state
    gd = np.linalg.norm(st["bases"][:, :2] - u.scenario.bases_goal, axis=1)
    gd0 = np.linalg.norm(u.scenario.bases_start[:, :2] - u.scenario.bases_goal, axis=1)
    m_last = margins[-1]
    rec = {"seed": seed, "steps": len(acts), "end": info["termination"] or "time limit",
           "base_goal_dist_start": gd0.round(2).tolist(), "base_goal_dist_end": gd.round(2).tolist(),
           "ee_goal_dist_end": float(np.linalg.norm(st["ee"] - u.scenario.ee_goal)),
           "sat_frac": float(np.mean(np.abs(acts) > 1)), "sat_frac_per_dim": np.mean(np.abs(acts) > 1, 0).round(2).tolist(),
           "margins_last": {k: round(v, 3) for k, v in m_last.items()},
           "min_margins": {k: round(min(m[k] for m in margins), 3) for k in m_last},
           "gamma_end": st["gamma"].round(3).tolist(),
           "wall": time.time() - t0}
    if lab:
        E = np.array(errs)
        rec["label_abs_err_mean_per_dim"] = E.mean(0).round(3).tolist()
        rec["label_err_last50_per_dim"] = E[-50:].mean(0).round(3).tolist()
        rec["expert_plans"] = lab.stats.plans; rec["expert_failed"] = lab.stats.failed_plans
    print(json.dumps(rec)); sys.stdout.flush()
