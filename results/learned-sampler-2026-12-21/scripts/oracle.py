# ruff: noqa
"""Upper bound: the mixture sampler with an oracle pool (a solved path of the same scene,
found with another planner seed, densified), against lambda = 0."""
import sys, statistics
import numpy as np
from agents.sampler_data import search_checker
from planners.registry import make_base_planner
from planners.samplers import MixtureSampler

def run(seed, sampler, rng_seed):
    chk = search_checker(seed, "paper")
    rrt = make_base_planner("adaptive-rrt", chk, chk.preset, sampler)
    rrt.max_iterations = 20000
    res = rrt.solve(np.random.default_rng(rng_seed), 60.0)
    return res, chk.collision_checks

def densify(M, step=0.05):
    out = [M[0]]
    for a, b in zip(M[:-1], M[1:]):
        n = max(1, int(np.ceil(np.max(np.linalg.norm(b - a, axis=-1)) / step)))
        out += [a + (b - a) * t for t in np.linspace(0, 1, n + 1)[1:]]
    return np.array(out)

lams = [0.25, 0.5, 0.75]
rows = {l: [] for l in [0] + lams}
for seed in range(int(sys.argv[1]), int(sys.argv[2])):
    r0, c0 = run(seed, None, seed)
    rows[0].append((r0.success, c0))
    ro, _ = run(seed, None, seed + 7777)  # the oracle's path: another planner seed
    if not ro.success:
        continue
    pool = densify(ro.tree.pos[ro.path])
    out = [seed, r0.success, c0, len(pool)]
    for l in lams:
        r, c = run(seed, MixtureSampler(pool, l), seed)
        rows[l].append((r.success, c)); out += [r.success, c]
    print(*out, flush=True)
for l, v in rows.items():
    print(l, "success", np.mean([s for s, _ in v]), "median checks", statistics.median(c for _, c in v))
