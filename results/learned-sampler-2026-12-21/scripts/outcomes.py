# ruff: noqa
"""Classify RRT iterations of the adaptive base search: sample kind and outcome."""
import os, sys, collections
os.environ["MCDPR_KERNELS"] = "numpy"
import numpy as np
from agents.sampler_data import search_checker
from planners.registry import make_base_planner
from planners import rrt as R

seeds = [int(s) for s in sys.argv[1:]] or [100000, 100001, 100002]
for seed in seeds:
    chk = search_checker(seed, "paper")
    rrt = make_base_planner("adaptive-rrt", chk, chk.preset, None)
    rrt.max_iterations = 20000
    cnt = collections.Counter()
    orig_edge, orig_add = rrt._edge_violations, rrt._add_candidate
    state = {}
    def edge(tree, parent, M1, _o=orig_edge):
        bad = _o(tree, parent, M1)
        state.setdefault("edge", bad.any())
        return bad
    def add(tree, near, parent, M1, arrived, _o=orig_add):
        k = _o(tree, near, parent, M1, arrived)
        state["wit"] = k is None
        return k
    rrt._edge_violations, rrt._add_candidate = edge, add
    orig_sample = rrt.sampler.sample
    def sample(rng, ctx, _o=orig_sample):
        out = _o(rng, ctx)
        # record per iteration: previous state
        if "it" in state:
            kind = state["kind"]
            if state.get("edge"): cnt[(kind, "edge")] += 1
            elif state.get("wit"): cnt[(kind, "witness")] += 1
            elif "wit" in state: cnt[(kind, "added")] += 1
            else: cnt[(kind, "noop")] += 1
        g = ctx.goal_extended[ctx.parent]
        state.clear(); state["it"] = 1
        state["kind"] = "greedy" if not g.all() else "explore"
        return out
    rrt.sampler.sample = sample
    res = rrt.solve(np.random.default_rng(seed), 60.0)
    print(seed, res.success, res.iterations, res.tree.n, dict(sorted(cnt.items())))
