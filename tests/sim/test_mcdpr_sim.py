"""The MCDPR in PyBullet: the end-effector hangs where commanded with the model's tensions."""

from __future__ import annotations

import numpy as np

from mcdpr_gym.model.indices import cable_state
from mcdpr_gym.model.statics import tension_distribution
from mcdpr_gym.scenario import scenario_from_seed
from mcdpr_gym.sim.mcdpr import MCDPRSim


def test_end_effector_hangs_at_the_commanded_position_with_the_models_tensions():
    scn = scenario_from_seed(0)
    robot = scn.resolve().robot
    P = np.asarray(scn.ee_start, dtype=float)
    with MCDPRSim(scn, robot) as sim:
        sim.step(P, 480)  # 2 s
        assert np.linalg.norm(sim.ee_position() - P) < 1e-3
        assert np.all(sim.tensions >= robot.t_min) and np.all(sim.tensions <= robot.t_max)
        cs = cable_state(np.asarray(scn.bases_start), P, robot)
        model = tension_distribution(cs.u, cs.c0, cs.C, robot).tensions
        assert np.allclose(sim.tensions, model, atol=0.5)
        assert np.all(sim.tilts() < np.radians(1.0))
        assert np.allclose(sim.base_poses(), scn.bases_start, atol=5e-3)


def test_end_effector_follows_a_commanded_step():
    scn = scenario_from_seed(0)
    robot = scn.resolve().robot
    target = np.asarray(scn.ee_start, dtype=float) + [0.1, -0.05, 0.1]
    with MCDPRSim(scn, robot) as sim:
        sim.step(target, 360)  # 1.5 s
        assert np.linalg.norm(sim.ee_position() - target) < 5e-3
        assert np.all(sim.tilts() < np.radians(1.0))
