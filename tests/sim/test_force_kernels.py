"""The compiled cable controller against its NumPy reference: forces, wrenches, feed-forward."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import linprog

from mcdpr_gym.config import get_preset
from mcdpr_gym.model.indices import cable_state
from mcdpr_gym.model.statics import closed_form_upright, upright_tensions
from mcdpr_gym.model.tipping import tipping_moments
from mcdpr_gym.scenario import scenario_from_seed
from mcdpr_gym.sim import force_kernels as fk
from mcdpr_gym.sim.bullet import BulletWorld, rotation_matrix
from mcdpr_gym.sim.mcdpr import FF_MARGIN, MCDPRSim, cable_tensions

ROBOT = get_preset("paper").robot


def _unit_quaternions(rng: np.random.Generator, n: int, tilt: float) -> np.ndarray:
    """``n`` quaternions ``(x, y, z, w)``: a random yaw, then a tilt of at most ``tilt`` [rad]
    about a random horizontal axis."""
    yaw = rng.uniform(-np.pi, np.pi, n)
    ang = rng.uniform(0.0, tilt, n)
    ax = rng.uniform(-np.pi, np.pi, n)
    q_tilt = np.column_stack([np.cos(ax) * np.sin(ang / 2), np.sin(ax) * np.sin(ang / 2),
                              np.zeros(n), np.cos(ang / 2)])
    q_yaw = np.column_stack([np.zeros(n), np.zeros(n), np.sin(yaw / 2), np.cos(yaw / 2)])
    x1, y1, z1, w1 = q_tilt.T
    x2, y2, z2, w2 = q_yaw.T
    return np.column_stack([w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
                            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
                            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2])


def _random_bodies(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Centre-of-mass poses ``(5, 7)`` of four tilted bases around a cube, and the bodies'
    centres of mass in their frames ``(5, 3)`` [m]."""
    poses = np.empty((5, 7))
    corners = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
    poses[:4, :2] = rng.uniform(0.5, 1.2) * corners + rng.normal(0.0, 0.1, (4, 2))
    poses[:4, 2] = rng.uniform(0.2, 0.4, 4)
    poses[4, :3] = rng.uniform([-0.3, -0.3, 0.4], [0.3, 0.3, 1.3])
    poses[:4, 3:] = _unit_quaternions(rng, 4, 0.3)
    poses[4, 3:] = _unit_quaternions(rng, 1, np.pi)
    offsets = np.zeros((5, 3))
    offsets[:4] = rng.normal(0.0, 0.05, (4, 3)) + [0.0, 0.0, 0.36]
    return poses, offsets


def _reference_frames(poses: np.ndarray, offsets: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    R = np.array([rotation_matrix(q) for q in poses[:, 3:]])
    return poses[:, :3] - np.einsum("bij,bj->bi", R, offsets), R


def test_body_frames_and_cable_points_match_numpy_on_random_states():
    rng = np.random.default_rng(0)
    heights, anchors = ROBOT.heights, ROBOT.anchors
    for _ in range(200):
        poses, offsets = _random_bodies(rng)
        origins, R = np.empty((5, 3)), np.empty((5, 3, 3))
        fk.body_frames(poses, offsets, origins, R)
        o_ref, R_ref = _reference_frames(poses, offsets)
        assert np.allclose(origins, o_ref, atol=1e-12) and np.allclose(R, R_ref, atol=1e-12)
        A, B = np.empty((8, 3)), np.empty((8, 3))
        fk.cable_end_points(origins, R, heights, anchors, A, B)
        A_ref = np.repeat(o_ref[:4], 2, axis=0) + heights[:, None] * np.repeat(R_ref[:4, :, 2],
                                                                               2, axis=0)
        assert np.allclose(A, A_ref, atol=1e-12)
        assert np.allclose(B, o_ref[4] + anchors @ R_ref[4].T, atol=1e-12)
        out = np.empty((4, 3))
        fk.base_poses_from_frames(origins, R, out)
        assert np.allclose(out[:, 2], np.arctan2(R_ref[:4, 1, 0], R_ref[:4, 0, 0]))


def test_cable_tensions_and_wrenches_match_numpy_on_random_states():
    rng = np.random.default_rng(1)
    dt = 1.0 / 120.0
    gains = np.array([dt, 400.0, 8.0, 8.0])
    clipped = 0
    for k in range(500):
        poses, offsets = _random_bodies(rng)
        origins, R = _reference_frames(poses, offsets)
        A = np.repeat(origins[:4], 2, axis=0) + ROBOT.heights[:, None] * \
            np.repeat(R[:4, :, 2], 2, axis=0)
        P = origins[4]
        B = P + ROBOT.anchors @ R[4].T
        P_cmd = P + rng.normal(0.0, 0.02, 3)
        t_ff = rng.uniform(-5.0, ROBOT.t_max + 5.0, 8)
        prev = rng.normal(0.0, 0.01, 8) if k % 2 else None
        t_ref, u_ref, e_ref = cable_tensions(A, P, B, P_cmd, t_ff, prev, dt, ROBOT)
        t, u, e = np.empty(8), np.empty((8, 3)), np.empty(8)
        fk.cable_tensions_feedback(A, B, P, P_cmd, t_ff, np.zeros(8) if prev is None else prev,
                                   prev is not None, gains, ROBOT.t_min, ROBOT.t_max, t, u, e)
        assert np.allclose(t, t_ref, atol=1e-9) and np.allclose(u, u_ref, atol=1e-12)
        assert np.allclose(e, e_ref, atol=1e-12)
        clipped += np.any((t == ROBOT.t_min) | (t == ROBOT.t_max))
        # net wrenches: the point forces' resultants and moments about the centres of mass; the
        # cube's act through its centre (no moment: the model's end-effector does not turn)
        force, torque = np.empty((5, 3)), np.empty((5, 3))
        fk.cable_wrenches(A, B, poses, t, u, force, torque)
        f = t[:, None] * u
        assert np.allclose(force[4], f.sum(axis=0)) and np.array_equal(torque[4], np.zeros(3))
        for j in range(4):
            c = [2 * j, 2 * j + 1]
            assert np.allclose(force[j], -f[c].sum(axis=0))
            assert np.allclose(torque[j], np.cross(A[c] - poses[j, :3], -f[c]).sum(axis=0))
    assert 50 < clipped < 500  # the tension bounds were exercised, and not always


def test_net_wrenches_move_pybullet_bodies_as_the_point_forces_do():
    scn = scenario_from_seed(0)
    rng = np.random.default_rng(2)
    with BulletWorld(timestep=1 / 120) as w1, BulletWorld(timestep=1 / 120) as w2:
        for w in (w1, w2):
            w.add_base("base", np.array([0.3, -0.2, 0.7]), ROBOT)
            w.add_box("ee", np.array([0.0, 0.0, 1.0]), ROBOT.ee_size, ROBOT.ee_mass,
                      inertia=0.01)
            w.step(24)
        names = ["base", "ee"]
        ids = [w2.bodies[n] for n in names]
        for _ in range(30):
            forces = rng.normal(0.0, 20.0, (2, 2, 3))  # two point forces per body [N]
            poses = w2.com_poses(ids, np.empty((2, 7)))
            points = poses[:, None, :3] + rng.normal(0.0, 0.3, (2, 2, 3))
            for b, name in enumerate(names):
                for i in range(2):
                    w1.apply_force(name, forces[b, i], points[b, i])
            torque = np.cross(points - poses[:, None, :3], forces).sum(axis=1)
            w2.apply_wrenches(ids, forces.sum(axis=1), torque, poses)
            w1.step()
            w2.step()
        for name in names:
            assert np.allclose(w1.frame(name)[0], w2.frame(name)[0], atol=1e-9)
            assert np.allclose(w1.velocity(name)[1], w2.velocity(name)[1], atol=1e-8)
    assert scn is not None


def _random_feedforward_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    side = rng.uniform(0.9, 2.4)
    signs = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=float)
    xy = 0.5 * side * signs + rng.normal(0.0, 0.15, size=(4, 2))
    bases = np.column_stack([xy, rng.uniform(-np.pi, np.pi, 4)])
    return bases, np.array([rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4),
                            rng.uniform(0.3, 1.4)])


def _constants() -> tuple:
    c = np.ascontiguousarray
    return (c(ROBOT.heights), c(ROBOT.anchors), c(ROBOT.contacts), c(ROBOT.com_offset, float),
            float(ROBOT.base_weight), c(-ROBOT.ee_weight), float(ROBOT.t_min), float(ROBOT.t_max))


def test_feedforward_kernel_matches_the_closed_form_and_the_lps_on_random_states():
    rng = np.random.default_rng(3)
    heights, anchors, contacts, com, weight, f, t_min, t_max = _constants()
    counts = {"closed form": 0, "margin target": 0, "less margin": 0, "none": 0}
    same_t = 0
    n = 300
    for _ in range(n):
        bases, P = _random_feedforward_state(rng)
        cs = cable_state(bases, P, ROBOT)
        t_cf, ok = closed_form_upright(cs.u, cs.c0, cs.C, ROBOT, FF_MARGIN)
        t = np.empty(8)
        m = fk.feedforward_tensions(bases, P, heights, anchors, contacts, com, weight, f, t_min,
                                    t_max, FF_MARGIN, t)
        if ok:
            counts["closed form"] += 1
            assert m == FF_MARGIN and np.allclose(t, t_cf, atol=1e-9)
            continue
        t_ref, m_ref = upright_tensions(cs.u, cs.c0, cs.C, ROBOT, t_cf, FF_MARGIN)
        if m_ref == -np.inf:
            counts["none"] += 1
            assert m == -np.inf and np.allclose(t, t_ref)
            continue
        counts["margin target" if m_ref > FF_MARGIN - 1e-6 else "less margin"] += 1
        assert m == pytest.approx(m_ref, abs=1e-6)
        # the same LP optimum: equilibrium, bounds, margin, and the L1 distance to the reference
        assert np.linalg.norm(cs.u.T @ t + ROBOT.ee_weight) < 1e-6
        assert np.all(t >= t_min) and np.all(t <= t_max)
        assert tipping_moments(cs.c0, cs.C, t).max() <= -m + 1e-6
        assert np.abs(t - t_cf).sum() == pytest.approx(np.abs(t_ref - t_cf).sum(), abs=1e-5)
        same_t += np.allclose(t, t_ref, atol=1e-5)
    # every branch was exercised; where the L1 optimum is unique both find the same tensions
    assert all(v > 0 for v in counts.values()), counts
    assert same_t >= 0.9 * (counts["margin target"] + counts["less margin"])


def test_simplex_agrees_with_highs_on_random_lps():
    rng = np.random.default_rng(4)
    status = {fk.LP_OK: 0, fk.LP_INFEASIBLE: 0}
    for _ in range(200):
        n, m_ub, m_eq = rng.integers(2, 10), rng.integers(1, 15), rng.integers(0, 3)
        G, h = rng.normal(size=(m_ub, n)), rng.normal(size=m_ub) + 0.5
        Aeq, beq = rng.normal(size=(m_eq, n)), rng.normal(size=m_eq)
        cost = rng.normal(size=n)
        lo, hi = -rng.uniform(0.5, 3.0, n), rng.uniform(0.5, 3.0, n)
        hi[rng.uniform(size=n) < 0.2] = np.inf
        res = linprog(cost, A_ub=G, b_ub=h, A_eq=Aeq if m_eq else None,
                      b_eq=beq if m_eq else None, bounds=list(zip(lo, hi, strict=True)),
                      method="highs")
        x = np.empty(n)
        got = fk.simplex_bounded(cost, G, h, Aeq, beq, lo, hi, x)
        if res.status == 3:  # unbounded: our LPs never are
            continue
        assert got == (fk.LP_OK if res.status == 0 else fk.LP_INFEASIBLE)
        status[got] += 1
        if got == fk.LP_OK:
            assert cost @ x == pytest.approx(res.fun, abs=1e-7)
            assert np.all(G @ x <= h + 1e-8) and np.allclose(Aeq @ x, beq, atol=1e-8)
            assert np.all(x >= lo - 1e-9) and np.all(x <= hi + 1e-9)
    assert status[fk.LP_OK] > 50 and status[fk.LP_INFEASIBLE] > 10


def _trajectory(monkeypatch: pytest.MonkeyPatch, mode: str, seed: int = 3) -> np.ndarray:
    monkeypatch.setenv("MCDPR_KERNELS", mode)
    scn = scenario_from_seed(seed)
    rng = np.random.default_rng(seed)
    P = np.asarray(scn.ee_start, dtype=float)
    rows = []
    with MCDPRSim(scn, scn.resolve().robot, timestep=1 / 120) as sim:
        sim.step(P, 24)
        for _ in range(10):
            sim.drive(rng.uniform(-0.1, 0.1, 4), rng.uniform(-0.2, 0.2, 4))
            P_next = P + rng.uniform(-0.01, 0.01, 3)
            sim.step(P_next, 12, P_from=P)
            P = P_next
            rows.append(np.r_[sim.base_poses().ravel(), sim.ee_position(), sim.tilts(),
                              sim.tensions, sim.feedforward_tensions, sim.feasible])
    return np.array(rows)


def test_compiled_sim_follows_the_numpy_sim_and_repeats_itself(monkeypatch):
    ref = _trajectory(monkeypatch, "numpy")
    got = _trajectory(monkeypatch, "numba")
    assert np.array_equal(got, _trajectory(monkeypatch, "numba"))  # same seed, same result
    # 1 s of driving: the LP tolerances (HiGHS 1e-7) and rounding are all that differ
    assert np.abs(got[:, :12] - ref[:, :12]).max() < 1e-4  # base poses [m, rad]
    assert np.abs(got[:, 12:15] - ref[:, 12:15]).max() < 1e-5  # cube [m]
    assert np.abs(got[:, 19:] - ref[:, 19:]).max() < 1e-2  # tensions [N], feasibility


def test_model_state_matches_cable_state_and_the_env_indices(monkeypatch):
    from mcdpr_gym.envs.core import indices

    scn = scenario_from_seed(0)
    rng = np.random.default_rng(6)
    with MCDPRSim(scn, ROBOT) as sim:
        for _ in range(200):
            bases, P = _random_feedforward_state(rng)
            ref = cable_state(bases, P, ROBOT)
            monkeypatch.setenv("MCDPR_KERNELS", "numba")
            cs, gamma = sim.model_state(bases, P)
            for field in ("a", "l", "length", "u", "c0", "C"):
                assert np.allclose(getattr(cs, field), getattr(ref, field), rtol=0, atol=1e-12)
            assert np.allclose(gamma, indices(ref, ROBOT), rtol=0, atol=1e-9)
            monkeypatch.setenv("MCDPR_KERNELS", "numpy")
            assert np.array_equal(sim.model_state(bases, P)[1], indices(ref, ROBOT))
