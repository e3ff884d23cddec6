# ruff: noqa
"""Rules for using a proposal pool in the base search, with an oracle pool (a solved path of the
same scene, another planner seed, densified to 0.05 m) or the learned pool, against lambda = 0.

    python pool_rules.py A B RULE MODE K LAMBDAS    (scenarios A..B-1; MODE oracle or learned)

RULE: ``mixture`` (the production MixtureSampler: a pool point closer to the goal than the
frontier, compiled loop), ``local`` (among the K nearest to the frontier of those closer to the
goal), ``ordered`` (the route point after the one nearest the frontier, up to K ahead),
``perbase`` (per base, the point of its own route about eta ahead), ``cone`` (``local`` among the
points inside every base's eq. 4 cone). The rules other than ``mixture`` run the Python loop."""
import sys, statistics, time
from dataclasses import dataclass
import numpy as np
from agents.sampler_data import search_checker
from agents.learned_sampler import load_model, learned_pool
from planners.registry import make_base_planner
from planners.samplers import MixtureSampler, _to_goal
import planners.rrt as R


@dataclass
class Rule(MixtureSampler):
    k: int = 8
    rule: str = "local"
    dirs: object = None  # the tree's directions of travel, for the cone rule

    def sample(self, rng, ctx):
        if self.active and ctx.goal_extended[ctx.parent].all() and rng.uniform() < self.lam:
            f = ctx.positions[ctx.parent]
            out = getattr(self, "_" + self.rule)(rng, ctx, f)
            if out is not None:
                return np.clip(out, ctx.lower, ctx.upper)
        return self.fallback.sample(rng, ctx)

    def _pick_near(self, rng, f, ahead):
        d = np.sum(np.linalg.norm(self.pool[ahead] - f, axis=-1), axis=-1)
        near = ahead[np.argsort(d, kind="stable")[: self.k]]
        return self.pool[near[rng.integers(len(near))]]

    def _closer(self, ctx, f):
        tg = np.sum(np.linalg.norm(self.pool - ctx.goal, axis=-1), axis=-1)
        return tg < _to_goal(f, ctx.goal)

    def _local(self, rng, ctx, f):
        ahead = np.flatnonzero(self._closer(ctx, f))
        return self._pick_near(rng, f, ahead) if ahead.size else None

    def _cone(self, rng, ctx, f):
        dirs = self.dirs[ctx.parent]
        step = self.pool - f  # (P, 4, 2)
        n = np.linalg.norm(step, axis=-1)
        cone = np.all((np.sum(step * dirs, axis=-1) > 0.0) | (np.linalg.norm(dirs, axis=-1) == 0)
                      | (n < 1e-9), axis=-1)
        ahead = np.flatnonzero(self._closer(ctx, f) & cone)
        return self._pick_near(rng, f, ahead) if ahead.size else None

    def _ordered(self, rng, ctx, f):
        d = np.sum(np.linalg.norm(self.pool - f, axis=-1), axis=-1)
        i = min(int(np.argmin(d)) + 1 + int(rng.integers(self.k)), len(self.pool) - 1)
        return self.pool[i]

    def _perbase(self, rng, ctx, f):
        out = np.empty((4, 2))
        for j in range(4):
            d = np.linalg.norm(self.pool[:, j] - f[j], axis=-1)
            i = int(np.argmin(d))
            far = np.flatnonzero((np.arange(len(d)) > i) & (d >= 0.2 * (0.5 + rng.uniform())))
            out[j] = self.pool[far[0], j] if far.size else ctx.goal[j]
        return out


def run(seed, sampler, rng_seed, chk=None):
    chk = chk or search_checker(seed, "paper")
    rrt = make_base_planner("adaptive-rrt", chk, chk.preset, sampler)
    rrt.max_iterations = 20000
    orig_add = R.Tree.add
    if isinstance(sampler, Rule) and sampler.rule == "cone":
        def add(self_, pos, direction, *a, **kw):
            sampler.dirs = self_.direction
            return orig_add(self_, pos, direction, *a, **kw)
        R.Tree.add = add
    try:
        res = rrt.solve(np.random.default_rng(rng_seed), 60.0)
    finally:
        R.Tree.add = orig_add
    return res, chk.collision_checks


def densify(M, step=0.05):
    out = [M[0]]
    for a, b in zip(M[:-1], M[1:]):
        n = max(1, int(np.ceil(np.max(np.linalg.norm(b - a, axis=-1)) / step)))
        out += [a + (b - a) * t for t in np.linspace(0, 1, n + 1)[1:]]
    return np.array(out)


if __name__ == "__main__":
    rule, mode, k = sys.argv[3], sys.argv[4], int(sys.argv[5])
    lams = [float(x) for x in sys.argv[6].split(",")]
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
        out = [seed, r0.success, c0]
        for l in lams:
            chk = search_checker(seed, "paper")
            if mode == "learned":
                pool, _ = learned_pool(model, chk, 512, seed)  # its checks counted in chk
            smp = MixtureSampler(pool, l) if rule == "mixture" else Rule(pool, l, k=k, rule=rule)
            r, c = run(seed, smp, seed, chk)
            rows[l].append((r.success, c)); out += [r.success, c]
        print(*out, flush=True)
    for l, v in rows.items():
        print(l, "success", np.mean([s for s, _ in v]), "median checks",
              statistics.median(c for _, c in v))
