# ruff: noqa
"""Edge failures of the adaptive base search: move (eq. 2, 3, arena) vs turn (eq. 4), per base."""
import os, sys, collections
os.environ["MCDPR_KERNELS"] = "numpy"
import numpy as np
from agents.sampler_data import search_checker
from planners.registry import make_base_planner

for seed in [int(s) for s in sys.argv[1:]]:
    chk = search_checker(seed, "paper")
    rrt = make_base_planner("adaptive-rrt", chk, chk.preset, None)
    rrt.max_iterations = 20000
    cnt = collections.Counter()
    def edge(tree, parent, M1):
        M0 = tree.pos[parent]
        mv = chk.move_violations(M0, M1)
        tu = chk.turn_violations(tree.direction[parent], M0, M1)
        cnt["edges"] += 1
        cnt["move"] += mv.any(); cnt["turn"] += tu.any(); cnt["turn_only"] += tu.any() and not mv.any()
        cnt["bases_bad_mean"] += int((mv | tu).sum())
        return mv | tu
    rrt._edge_violations = edge
    res = rrt.solve(np.random.default_rng(seed), 60.0)
    print(seed, res.success, res.iterations, res.tree.n, dict(cnt))
