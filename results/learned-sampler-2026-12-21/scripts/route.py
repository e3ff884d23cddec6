# ruff: noqa
"""Learned pool -> a route: lazy shortest path (eq. 15) over a k-NN graph of start, the valid
draws and goal, edges move-checked lazily; the route resampled to eta/2 is the pool."""
import sys, statistics, time, itertools
import numpy as np
from scipy.sparse.csgraph import dijkstra, csgraph_from_dense
from agents.sampler_data import search_checker, _adaptive_rrt, oracle_pool
from agents.learned_sampler import load_model, learned_pool
from planners.samplers import MixtureSampler
from planners.shortcut import resample

def route(chk, pool, k=10, rounds=300):
    scn = chk.scenario
    start = np.asarray(scn.bases_start, float)[:, :2]; goal = np.asarray(scn.bases_goal, float)
    X = np.concatenate([start[None], pool, goal[None]]); N = len(X)
    D = np.sum(np.linalg.norm(X[:, None] - X[None], axis=-1), axis=-1)
    W = np.full((N, N), np.inf); nn = np.argsort(D, axis=1)[:, 1:k + 1]
    for i in range(N):
        W[i, nn[i]] = D[i, nn[i]]; W[nn[i], i] = D[i, nn[i]]
    eta = chk.preset.planner.eta; ok = {}
    for r in range(rounds):
        dist, pred = dijkstra(csgraph_from_dense(W, null_value=np.inf), indices=0, return_predecessors=True)
        if not np.isfinite(dist[N - 1]):
            return None
        seq = [N - 1]
        while seq[-1] != 0: seq.append(pred[seq[-1]])
        seq = seq[::-1]; removed = False
        for a, b in itertools.pairwise(seq):
            key = (min(a, b), max(a, b))
            if key not in ok:
                fine = resample(X[a], X[b], eta)
                prev = np.concatenate([X[a][None], fine[:-1]])
                ok[key] = not any(chk.move_violations(p, m[None])[0].any() for p, m in zip(prev, fine))
            if not ok[key]:
                W[a, b] = W[b, a] = np.inf; removed = True
        if not removed:
            M = X[seq]
            return np.concatenate([M[:1]] + [resample(a, b, eta / 2) for a, b in zip(M[:-1], M[1:])])
    return None

model = load_model("checkpoints/sampler_flow.pt")
lams = [0.25, 0.5, 0.75]; k = int(sys.argv[3]); npool = int(sys.argv[4])
rows = {("plain", 0): []}
for seed in range(int(sys.argv[1]), int(sys.argv[2])):
    chk = search_checker(seed, "paper"); t0 = time.process_time()
    res = _adaptive_rrt(chk, None, 20000).solve(np.random.default_rng(seed), 60.0)
    rows[("plain", 0)].append((res.success, chk.collision_checks, time.process_time() - t0))
    out = [seed, res.success, chk.collision_checks]
    for lam in lams:
        chk = search_checker(seed, "paper"); t0 = time.process_time()
        pool, _ = learned_pool(model, chk, npool, seed)
        rt = route(chk, pool, k)
        t1 = time.process_time()
        smp = MixtureSampler(rt if rt is not None else pool, lam)
        res = _adaptive_rrt(chk, smp, 20000).solve(np.random.default_rng(seed), 60.0)
        rows.setdefault(("route", lam), []).append((res.success, chk.collision_checks, time.process_time() - t0))
        out += [rt is not None, res.success, chk.collision_checks, round(t1 - t0, 3)]
    print(*out, flush=True)
for key, v in rows.items():
    print(key, "success", np.mean([s for s, _, _ in v]), "median checks", statistics.median(c for _, c, _ in v), "median cpu", round(statistics.median(c for _, _, c in v), 4))
