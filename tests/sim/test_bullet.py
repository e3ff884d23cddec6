"""The PyBullet seam: bodies by name, state save/restore, and the tipping physics vs the model."""

from __future__ import annotations

import numpy as np
import pytest

from mcdpr_gym.config import get_preset
from mcdpr_gym.sim.bullet import BulletWorld, up_vector
from mcdpr_gym.sim.tipping_check import (
    TIP_ANGLE,
    TipCase,
    predicted_moments,
    random_case,
    simulate_tip,
)

ROBOT = get_preset("paper").robot


def test_a_base_stands_still_on_its_contacts_and_state_restores():
    with BulletWorld() as world:
        world.add_base("b", np.array([1.0, 2.0, 0.5]), ROBOT)
        world.add_cylinder("o", 3.0, 3.0, 0.25, 0.4)
        start = world.save_state()
        world.step(240)
        origin, _ = world.frame("b")
        assert np.allclose(origin[:2], [1.0, 2.0], atol=2e-3) and abs(origin[2]) < 0.01
        assert world.tilt("b") < np.radians(0.5)
        world.apply_force("b", [0.0, 0.0, 5000.0], origin)
        world.step(10)
        assert world.frame("b")[0][2] > origin[2] + 0.01  # pushed up
        world.restore_state(start)
        assert np.allclose(world.frame("b")[0], [1.0, 2.0, 0.0], atol=1e-9)
        with pytest.raises(ValueError, match="already exists"):
            world.add_cylinder("o", 0.0, 0.0, 0.1, 0.1)


def test_up_vector_of_identity_and_a_quarter_turn_about_x():
    assert np.allclose(up_vector(np.array([0.0, 0.0, 0.0, 1.0])), [0, 0, 1])
    s = np.sqrt(0.5)
    assert np.allclose(up_vector(np.array([s, 0.0, 0.0, s])), [0, -1, 0])


def test_model_tipping_prediction_agrees_with_pybullet_on_random_cases():
    rng = np.random.default_rng(1)
    agree, tips = 0, 0
    n = 25
    for _ in range(n):
        case = random_case(rng, ROBOT)
        pred = predicted_moments(case, ROBOT).max() > 0.0
        tips += pred
        agree += pred == (simulate_tip(case, ROBOT) > TIP_ANGLE)
    assert 0 < tips < n  # both outcomes occur
    assert agree >= n - 1


def test_gravity_alone_never_tips_and_a_strong_outward_pull_does():
    bases = np.array([[-0.7, -0.7, 0.0], [0.7, -0.7, 0.0], [0.7, 0.7, 0.0], [-0.7, 0.7, 0.0]])
    P = np.array([0.0, 0.0, 0.8])
    none = TipCase(bases, P, 0, np.zeros(2))
    assert predicted_moments(none, ROBOT).max() < 0 and simulate_tip(none, ROBOT) < TIP_ANGLE
    hard = TipCase(bases, P, 0, np.array([0.0, 3.0 * ROBOT.t_max]))
    assert predicted_moments(hard, ROBOT).max() > 0 and simulate_tip(hard, ROBOT) > TIP_ANGLE


def test_tipping_verdicts_do_not_depend_on_the_physics_rate_down_to_60_hz():
    rng = np.random.default_rng(5)
    for _ in range(12):
        case = random_case(rng, ROBOT)
        at_240 = simulate_tip(case, ROBOT, timestep=1 / 240) > TIP_ANGLE
        assert (simulate_tip(case, ROBOT, timestep=1 / 60) > TIP_ANGLE) == at_240


def test_a_held_body_stays_where_it_is_and_a_free_one_falls():
    with BulletWorld(timestep=1.0 / 80.0) as world:
        world.add_box("held", np.array([0.0, 0.0, 1.0]), 0.1, 1.0)
        world.add_box("free", np.array([1.0, 0.0, 1.0]), 0.1, 1.0)
        world.hold("held")
        world.step(40)
        assert world.frame("held")[0][2] == pytest.approx(1.0, abs=1e-9)
        assert world.frame("free")[0][2] < 0.5


def test_importing_pybullet_prints_nothing_on_stderr():
    """PyBullet's import banner ("pybullet build time: ...") would be a second line on stderr
    after a command's one-line error (``mcdpr replay --every 0``)."""
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-c", "import mcdpr_gym.sim.bullet"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stderr == "", r.stderr
