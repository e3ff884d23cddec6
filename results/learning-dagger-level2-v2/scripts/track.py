# ruff: noqa  (an exploratory script, kept as it ran; see README.md)
import sys, json, numpy as np, torch
torch.set_num_threads(1)
import gymnasium as gym
import mcdpr_gym  # noqa
from agents.dagger import PlanLabeller, expert_generator, tracking_distance
ck = torch.load(sys.argv[1], weights_only=False); seed = int(sys.argv[2]); kw = json.loads(sys.argv[3])
h = ck["h"]; keep = ck["keep"]; layers = []; n = int(keep.sum())
for w in h: layers += [torch.nn.Linear(n, w), torch.nn.Tanh()]; n = w
net = torch.nn.Sequential(*layers, torch.nn.Linear(n, 11)); net.load_state_dict(ck["net"])
mu, sd = [torch.as_tensor(ck[k], dtype=torch.float32) for k in ("mu", "sd")]
f = lambda x: net(((torch.as_tensor(x) - mu) / sd)[..., torch.as_tensor(keep)])
env = gym.make("mcdpr_gym/MCDPRKinematic-v0", difficulty=2, max_episode_steps=2000)
obs, _ = env.reset(seed=seed, options={"scenario_seed": seed}); u = env.unwrapped
lab = PlanLabeller(resync=0.005, drift=10.0, **kw); lab.reset(u.scenario, u.active_preset, u.config, expert_generator(0, seed))
np.set_printoptions(precision=2, suppress=True, linewidth=220); k = 0
while True:
    e = lab.label(u.state)
    with torch.no_grad(): a = np.clip(f(obs[None])[0].numpy(), -1, 1)
    tr = lab.tracker; dist = tracking_distance(u.state["bases"], u.state["ee"], tr.bases, tr.ee).min()
    if k % 20 == 0: print(k, "dist %.3f" % dist, "tau %.1f/%.1f" % (lab.tau, tr.duration), "err", np.abs(a - e), "m", {n: round(v, 2) for n, v in u.state["margins"].items()})
    obs, r, te, trn, info = env.step(a); k += 1
    if te or trn: print(k, info["termination"], "dist %.3f" % dist); break
