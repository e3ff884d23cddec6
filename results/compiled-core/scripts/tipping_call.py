"""Nanoseconds per call of ``kernels.tipping_coefficients_eq12_13`` from compiled code (the
env's step calls it once per env), in a numba loop of 200 000 calls, best of 5. Run it for each
commit with ``PYTHONPATH`` set to its clone:

    OMP_NUM_THREADS=1 PYTHONPATH=CLONE python results/compiled-core/scripts/tipping_call.py
"""

import time

import numba
import numpy as np

from mcdpr_gym.config import get_preset
from mcdpr_gym.model import kernels as K

R = get_preset("paper").robot


@numba.njit
def loop(b, a, u, contacts, com, w, c0, C, n):
    s = 0.0
    for _ in range(n):
        K.tipping_coefficients_eq12_13(b, a, u, contacts, com, w, c0, C)
        s += C[0, 0, 0]
    return s


b = np.array([[0.0, 0, 0.3], [2, 0, 1.0], [2, 2, 2.0], [0, 2, -1.0]])
a = np.random.default_rng(0).normal(size=(8, 3))
u = a / np.linalg.norm(a, axis=1, keepdims=True)
c0, C = np.empty((4, 3)), np.empty((4, 3, 2))
com, contacts = np.asarray(R.com_offset, float), np.asarray(R.contacts, float)
loop(b, a, u, contacts, com, float(R.base_weight), c0, C, 10)
ts = []
for _ in range(5):
    t = time.perf_counter()
    loop(b, a, u, contacts, com, float(R.base_weight), c0, C, 200000)
    ts.append(time.perf_counter() - t)
print(f"ns per call {min(ts) / 200000 * 1e9:.1f}")
