"""Does a simulated base tip exactly when the model (eq. 12–13) says it does?

One base of a formation stands alone in a :class:`~mcdpr_gym.sim.bullet.BulletWorld`; its two
cables pull with given tensions along the model's cable directions (force ``−t u`` at the exit
point ``A_ij``, re-applied before every physics step) for ``duration`` seconds. The base counts as
tipped when its tilt exceeds ``TIP_ANGLE``. The model predicts a tip when any of its three
tipping moments ``c0 + C·t`` is positive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mcdpr_gym.config import RobotConfig
from mcdpr_gym.model.indices import cable_state
from mcdpr_gym.sim.bullet import BulletWorld, rotation_matrix

TIP_ANGLE = np.radians(10.0)  # tilt that counts as tipped [rad]


@dataclass(frozen=True)
class TipCase:
    """One base ``j`` of formation ``bases (4, 3)`` pulled by its cables toward ``P (3,)``
    with tensions ``t (2,)`` [N] (lower, upper cable)."""

    bases: np.ndarray
    P: np.ndarray
    j: int
    t: np.ndarray


def predicted_moments(case: TipCase, robot: RobotConfig) -> np.ndarray:
    """The model's three tipping moments [N·m] of the case's base (> 0: tips about that edge)."""
    cs = cable_state(case.bases, case.P, robot)
    return cs.c0[case.j] + cs.C[case.j] @ case.t


SETTLE_S = 0.2  # the base settles on its contacts this long before the pull [s]


def simulate_tip(case: TipCase, robot: RobotConfig, duration: float = 1.0,
                 timestep: float = 1.0 / 240.0) -> float:
    """Largest tilt [rad] of the base within ``duration`` [s] of pulling, in physics steps of
    ``timestep`` [s]."""
    cs = cable_state(case.bases, case.P, robot)
    k = [2 * case.j, 2 * case.j + 1]
    forces = -case.t[:, None] * cs.u[k]  # (2, 3) on the base [N]
    local = [np.array([0.0, 0.0, h]) for h in robot.exit_heights]
    worst = 0.0
    with BulletWorld(timestep=timestep, gravity=robot.gravity) as world:
        world.add_base("base", case.bases[case.j], robot)
        world.step(max(round(SETTLE_S / timestep), 1))
        for _ in range(round(duration / world.timestep)):
            origin, quat = world.frame("base")
            R = rotation_matrix(quat)
            for f, a in zip(forces, local, strict=True):
                world.apply_force("base", f, origin + R @ a)
            world.step()
            worst = max(worst, world.tilt("base"))
            if worst > TIP_ANGLE:
                break
    return worst


def random_case(rng: np.random.Generator, robot: RobotConfig) -> TipCase:
    """A random formation (square of 0.9–2.2 m, random headings), end-effector inside it, base,
    and tensions uniform in ``[0, 2·t_max]`` (so that both outcomes occur)."""
    side = rng.uniform(0.9, 2.2)
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
    xy = 0.5 * side * signs + rng.normal(0.0, 0.1, size=(4, 2))
    bases = np.column_stack([xy, rng.uniform(-np.pi, np.pi, 4)])
    P = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-0.3, 0.3), rng.uniform(0.4, 1.3)])
    return TipCase(bases, P, int(rng.integers(4)), rng.uniform(0.0, 2.0 * robot.t_max, 2))
