"""Plan paper seeds A..B-1 and write, per seed, a digest of the trajectory (t, bases, ee), the
CPU time, the end-effector checks and the end-effector stage's time, as JSON: run it for two
commits at the same time (one per core, ``PYTHONPATH`` set to each one's clone) and compare the
digests (identical plans) and the times:

    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 PYTHONPATH=CLONE python same_plans.py 60000 60060 OUT.json
"""

import hashlib
import json
import sys
import time

import numpy as np

from mcdpr_gym.scenario import scenario_from_seed
from planners.collaborative import plan_scenario

out = {}
for seed in range(int(sys.argv[1]), int(sys.argv[2])):
    t = time.process_time()
    p = plan_scenario(scenario_from_seed(seed), seed=seed, time_limit=60, max_iterations=100000)
    cpu = time.process_time() - t
    blob = b"".join(np.ascontiguousarray(p.trajectory[k]).tobytes() for k in ("t", "bases", "ee"))
    digest = hashlib.sha256(blob).hexdigest()[:12] if p.success else "fail"
    out[seed] = (digest, cpu, p.stats.get("ee_checks"), p.timing.get("ee_s"))
with open(sys.argv[3], "w") as f:
    json.dump(out, f)
