# ruff: noqa
"""A local pick rule: the pool proposal drawn among the k nearest (eq. 15) to the frontier of
those closer to the goal than it; oracle pool and learned pool, against lambda = 0."""
import sys, statistics, time
from dataclasses import dataclass
import numpy as np
from agents.sampler_data import search_checker
from agents.learned_sampler import load_model, learned_pool
from planners.registry import make_base_planner
from planners.samplers import MixtureSampler, _to_goal

@dataclass
class LocalMixture(MixtureSampler):
    k: int = 8
    def sample(self, rng, ctx):
        if self.active and ctx.goal_extended[ctx.parent].all() and rng.uniform() < self.lam:
            f = ctx.positions[ctx.parent]
            dirs = self.dirs[ctx.parent]
            tg = np.sum(np.linalg.norm(self.pool - ctx.goal, axis=-1), axis=-1)
            step = self.pool - f  # (P, 4, 2)
            n = np.linalg.norm(step, axis=-1)
            cone = np.all((np.sum(step * dirs, axis=-1) > 0.0) | (np.linalg.norm(dirs, axis=-1) == 0) | (n < 1e-9), axis=-1)
            ahead = np.flatnonzero((tg < _to_goal(f, ctx.goal)) & cone)
            if ahead.size:
                d = np.sum(np.linalg.norm(self.pool[ahead] - f, axis=-1), axis=-1)
                near = ahead[np.argsort(d, kind="stable")[: self.k]]
                return np.clip(self.pool[near[rng.integers(len(near))]], ctx.lower, ctx.upper)
        return self.fallback.sample(rng, ctx)

def run(seed, sampler, rng_seed, chk=None):
    chk = chk or search_checker(seed, "paper")
    rrt = make_base_planner("adaptive-rrt", chk, chk.preset, sampler)
    rrt.max_iterations = 20000
    if sampler is not None:
        import planners.rrt as R
        orig_add = R.Tree.add
        def add(self_, pos, direction, *a, **kw):
            sampler.dirs = self_.direction
            return orig_add(self_, pos, direction, *a, **kw)
        R.Tree.add = add
    res = rrt.solve(np.random.default_rng(rng_seed), 60.0)
    if sampler is not None: R.Tree.add = orig_add
    return res, chk.collision_checks

def densify(M, step=0.05):
    out = [M[0]]
    for a, b in zip(M[:-1], M[1:]):
        n = max(1, int(np.ceil(np.max(np.linalg.norm(b - a, axis=-1)) / step)))
        out += [a + (b - a) * t for t in np.linspace(0, 1, n + 1)[1:]]
    return np.array(out)

mode, k = sys.argv[3], int(sys.argv[4])
lams = [float(x) for x in sys.argv[5].split(",")]
model = load_model("checkpoints/sampler_flow.pt") if mode == "learned" else None
rows = {l: [] for l in [0] + lams}
for seed in range(int(sys.argv[1]), int(sys.argv[2])):
    r0, c0 = run(seed, None, seed)
    rows[0].append((r0.success, c0))
    if mode == "oracle":
        ro, _ = run(seed, None, seed + 7777)
        if not ro.success:
            continue
        pool = densify(ro.tree.pos[ro.path])
    else:
        chk = search_checker(seed, "paper")
        pool, _ = learned_pool(model, chk, 512, seed)
    out = [seed, r0.success, c0, len(pool)]
    for l in lams:
        chk = search_checker(seed, "paper")
        c_extra = 0
        if mode == "learned":
            pool, _ = learned_pool(model, chk, 512, seed); c_extra = 0  # counted in chk
        r, c = run(seed, LocalMixture(pool, l, k=k), seed, chk)
        rows[l].append((r.success, c)); out += [r.success, c]
    print(*out, flush=True)
for l, v in rows.items():
    print(l, "success", np.mean([s for s, _ in v]), "median checks", statistics.median(c for _, c in v))
