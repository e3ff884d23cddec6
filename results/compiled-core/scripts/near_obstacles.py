"""How many obstacles lie near a waypoint's formation: the end-effector search's waypoints of
paper seeds 60000–60009, the obstacles within ``L_c`` + the eq. 5 slack of the bases' xy box
grown by 0.3 m (about what the cube and the cables span beyond the columns). An exploratory
measurement behind docs/planner.md's "2.9 of the 10 obstacles"; one process:

    OMP_NUM_THREADS=1 python results/compiled-core/scripts/near_obstacles.py
"""

import numpy as np

from mcdpr_gym.scenario import scenario_from_seed
from planners import collaborative

seen = []
real = collaborative.ee_path


def spy(checker, bases, options, witness=None, around=None, deadline=None):
    seen.append((checker, bases.copy()))
    return real(checker, bases, options, witness=witness, around=around, deadline=deadline)


collaborative.ee_path = spy
for seed in range(60000, 60010):
    collaborative.plan_scenario(scenario_from_seed(seed), seed=seed, time_limit=60)
near = []
for checker, bases in seen:
    obs, reach = checker._obs, checker.preset.constraints.L_c + checker.slack[0]
    for b in bases:
        lo, hi = b[:, :2].min(0) - 0.3, b[:, :2].max(0) + 0.3
        dx = np.maximum(0, np.maximum(lo[0] - obs[:, 0], obs[:, 0] - hi[0]))
        dy = np.maximum(0, np.maximum(lo[1] - obs[:, 1], obs[:, 1] - hi[1]))
        near.append(int((np.hypot(dx, dy) - obs[:, 2] <= reach).sum()))
print(f"obstacles {len(seen[0][0]._obs)}; near a waypoint's formation: mean {np.mean(near):.2f},"
      f" median {np.median(near):.0f}, counts {np.bincount(near).tolist()}")
