"""The MCDPR in PyBullet: the end-effector hangs where commanded with the model's tensions."""

from __future__ import annotations

import numpy as np
import pytest

from mcdpr_gym.envs.core import EnvConfig
from mcdpr_gym.model.indices import cable_state
from mcdpr_gym.model.statics import closed_form_upright, upright_tensions
from mcdpr_gym.model.tipping import tipping_moments
from mcdpr_gym.scenario import Scenario, scenario_from_seed
from mcdpr_gym.sim.mcdpr import (
    FB_LIMIT,
    FF_MARGIN,
    MCDPRSim,
    cable_loop_number,
    cable_loop_stable,
)


def test_end_effector_hangs_at_the_commanded_position_with_the_models_tensions():
    scn = scenario_from_seed(0)
    robot = scn.resolve().robot
    P = np.asarray(scn.ee_start, dtype=float)
    with MCDPRSim(scn, robot) as sim:
        sim.step(P, 480)  # 2 s
        assert np.linalg.norm(sim.ee_position() - P) < 1e-3
        assert np.all(sim.tensions >= robot.t_min) and np.all(sim.tensions <= robot.t_max)
        cs = cable_state(np.asarray(scn.bases_start), P, robot)
        t_ref, ok = closed_form_upright(cs.u, cs.c0, cs.C, robot, FF_MARGIN)
        model, margin = (t_ref, FF_MARGIN) if ok else \
            upright_tensions(cs.u, cs.c0, cs.C, robot, t_ref, FF_MARGIN)
        assert np.allclose(sim.tensions, model, atol=0.5)
        # the feed-forward keeps every base FF_MARGIN (or the most the state allows) from tipping
        assert tipping_moments(cs.c0, cs.C, model).max() <= -min(margin, FF_MARGIN) + 1e-6
        assert np.all(sim.tilts() < np.radians(1.0))
        # the wheels' velocity motors brake softly: the bases creep by millimetres
        drift = sim.base_poses() - scn.bases_start
        assert np.abs(drift[:, :2]).max() < 5e-3 and np.abs(drift[:, 2]).max() < 1e-2


def test_end_effector_follows_a_commanded_step():
    scn = scenario_from_seed(0)
    robot = scn.resolve().robot
    target = np.asarray(scn.ee_start, dtype=float) + [0.1, -0.05, 0.1]
    with MCDPRSim(scn, robot) as sim:
        sim.step(target, 360)  # 1.5 s
        assert np.linalg.norm(sim.ee_position() - target) < 5e-3
        assert np.all(sim.tilts() < np.radians(1.0))


@pytest.mark.parametrize("kernels", ["numba", "numpy"])
def test_the_cube_does_not_turn_under_unbalanced_cable_moments(monkeypatch, kernels):
    """The model's end-effector translates only (eq. 1 balances forces, not moments): the
    cables pull the cube through its centre. Pulled at its corners, the cube turned by 178° in
    68 s of a plan's replay (docs/env.md, "The cube does not turn")."""
    monkeypatch.setenv("MCDPR_KERNELS", kernels)
    scn = scenario_from_seed(0)
    robot = scn.resolve().robot
    P = np.asarray(scn.ee_start, dtype=float)
    with MCDPRSim(scn, robot) as sim:
        for k in range(40):  # 10 s of commands off the centre, where the moments are unbalanced
            sim.step(P + 0.15 * np.array([np.cos(k / 3), np.sin(k / 3), 0.3 * np.sin(k / 5)]), 60)
        _, quat = sim.world.frame("ee")
        turned = 2.0 * np.degrees(np.arccos(min(1.0, abs(float(np.asarray(quat)[3])))))
        assert turned < 1e-3, turned
        assert np.linalg.norm(sim.ee_position() - (P + 0.15 * np.array(
            [np.cos(39 / 3), np.sin(39 / 3), 0.3 * np.sin(39 / 5)]))) < 0.02


# A flat formation of narrow scenario 515009 (its plan at t = 80 s): the bases nearly in a line,
# the cube low, so that most cables pull along x (λ_max of Σ u uᵀ is 7.06 of at most 8)
FLAT_BASES = [[2.547, 3.564, 5.495], [6.151, 3.558, 2.703], [8.235, 3.289, -0.935],
              [3.465, 3.278, -0.219]]
FLAT_EE = [4.826, 3.433, 0.62]


def _held_still(physics_hz: float) -> tuple[float, float]:
    """The cube held at its command for 2 s in the flat formation at ``physics_hz`` [Hz]: its
    largest speed [m/s] and largest length feedback [N] over the second second."""
    base = scenario_from_seed(515009, "paper-narrow")
    scn = Scenario.from_dict({**base.to_dict(), "bases_start": FLAT_BASES, "ee_start": FLAT_EE})
    P = np.asarray(FLAT_EE)
    speed, feedback = [], []
    with MCDPRSim(scn, scn.resolve().robot, timestep=1.0 / physics_hz) as sim:
        for _ in range(round(2 * physics_hz)):
            sim.step(P, 1)
            speed.append(float(np.linalg.norm(sim.ee_velocity())))
            feedback.append(float(np.abs(sim.tensions - sim.feedforward_tensions).max()))
    n = round(physics_hz)
    return max(speed[n:]), max(feedback[n:])


def test_the_cable_loop_is_quiet_at_the_default_physics_rate():
    """At the default rate the cube held still stays still in a flat formation; at 80 Hz (the
    default until 2026-12-21) it chattered: the feedback at its limit, the cube at 0.8 m/s, and
    a replay of the same scenario's plan left its reference by 5.3 cm (docs/env.md, "The cable
    loop's stability")."""
    robot = scenario_from_seed(515009, "paper-narrow").resolve().robot
    u = cable_state(np.asarray(FLAT_BASES), np.asarray(FLAT_EE), robot).u
    stiffest = float(np.linalg.eigvalsh(u.T @ u)[-1])
    assert stiffest > 6.5  # the formation is flat: most cables pull along one line
    assert cable_loop_number(1.0 / 80.0, robot.ee_mass, stiffest) > 4.0  # unstable at 80 Hz
    hz = EnvConfig().physics_hz
    assert cable_loop_stable(1.0 / hz, robot.ee_mass)
    speed, feedback = _held_still(hz)
    assert speed < 1e-3 and feedback < 0.01, (speed, feedback)
    with pytest.warns(RuntimeWarning, match="cable loop can be unstable"):
        speed, feedback = _held_still(80.0)
    assert speed > 0.3 and feedback > 0.9 * FB_LIMIT, (speed, feedback)  # what the test guards


def test_the_cable_loop_number_bounds_the_stable_rates():
    """The bound of :func:`cable_loop_number`: marginal (= 4) at 100 Hz for the 0.4 kg cube in
    the worst geometry (all cables along one line), stable above, unstable below; 80 Hz is
    unstable in the flat formation (λ = 7.06), and stable where λ is about 3."""
    assert cable_loop_number(1.0 / 100.0, 0.4) == pytest.approx(4.0)
    assert cable_loop_stable(1.0 / 120.0, 0.4) and cable_loop_stable(1.0 / 101.0, 0.4)
    assert not cable_loop_stable(1.0 / 99.0, 0.4) and not cable_loop_stable(1.0 / 80.0, 0.4)
    assert cable_loop_number(1.0 / 80.0, 0.4, stiffest=7.06) > 4.0
    assert cable_loop_number(1.0 / 80.0, 0.4, stiffest=3.0) < 4.0  # most formations were fine


def test_bases_drive_through_their_wheels():
    scn = scenario_from_seed(0)
    robot = scn.resolve().robot
    P = np.asarray(scn.ee_start, dtype=float)
    with MCDPRSim(scn, robot) as sim:
        sim.step(P, 48)
        start = sim.base_poses()
        sim.drive(np.full(4, 0.1), np.zeros(4))
        sim.step(P, 240)  # 1 s: ramp to 0.1 m/s in 0.2 s, then cruise
        moved = sim.base_poses() - start
        heading = np.column_stack([np.cos(start[:, 2]), np.sin(start[:, 2])])
        forward = np.sum(moved[:, :2] * heading, axis=1)
        assert np.all((forward > 0.07) & (forward < 0.1))
        assert np.all(np.abs(sim.base_speeds()[:, 0] - 0.1) < 0.02)
        sim.drive(np.zeros(4), np.full(4, 0.5))
        before = sim.base_poses()[:, 2]
        sim.step(P, 240)
        turned = np.angle(np.exp(1j * (sim.base_poses()[:, 2] - before)))
        assert np.all((turned > 0.3) & (turned < 0.5))


def test_render_is_an_rgb_image_and_build_resets_the_world():
    scn = scenario_from_seed(1)
    robot = scn.resolve().robot
    with MCDPRSim(scn, robot) as sim:
        img = sim.render(64, 48)
        assert img.shape == (48, 64, 3) and img.dtype == np.uint8 and img.std() > 0
        sim.drive(np.full(4, 0.2), np.zeros(4))
        sim.step(scn.ee_start, 120)
        sim.build(scn)
        assert np.allclose(sim.base_poses(), scn.bases_start, atol=1e-9)
        assert np.allclose(sim.ee_position(), scn.ee_start, atol=1e-9)


def test_upright_tensions_reach_the_target_margin_closest_to_the_reference():
    scn = scenario_from_seed(3)
    robot = scn.resolve().robot
    cs = cable_state(np.asarray(scn.bases_start), np.asarray(scn.ee_start, dtype=float), robot)
    t_ref, _ = closed_form_upright(cs.u, cs.c0, cs.C, robot)
    _, best = upright_tensions(cs.u, cs.c0, cs.C, robot, t_ref, 1e3)
    assert best > 0.0
    for target in (0.25 * best, 0.75 * best, 2.0 * best):
        t, m = upright_tensions(cs.u, cs.c0, cs.C, robot, t_ref, target)
        assert m == pytest.approx(min(target, best), rel=1e-6, abs=1e-6)
        np.testing.assert_allclose(cs.u.T @ t, -robot.ee_weight, atol=1e-6)  # equilibrium
        assert np.all(t >= robot.t_min - 1e-9) and np.all(t <= robot.t_max + 1e-9)
        assert tipping_moments(cs.c0, cs.C, t).max() <= -m + 1e-6
    # a lower target leaves the tensions nearer the reference (L1)
    t_lo, _ = upright_tensions(cs.u, cs.c0, cs.C, robot, t_ref, 0.25 * best)
    t_hi, _ = upright_tensions(cs.u, cs.c0, cs.C, robot, t_ref, 0.75 * best)
    assert np.abs(t_lo - t_ref).sum() <= np.abs(t_hi - t_ref).sum() + 1e-9
