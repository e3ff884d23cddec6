"""The robot half of the environments: how bases and end-effector move under an action.

* :class:`KinematicRobot` — N robots at once on the NumPy model alone: bases follow the
  differential-drive kinematics exactly, the end-effector follows its commanded velocity (the
  cable lengths follow from it), tensions come from the model's closed-form distribution, and a
  state tips when no tension distribution keeps every base upright (eq. 7, exact test). The
  kinematic envs run its compiled twin, :mod:`mcdpr_gym.envs.fused`, unless
  ``MCDPR_KERNELS=numpy``: this class is the reference the fused step is tested against.
* :class:`BulletRobot` — one robot in PyBullet (:class:`~mcdpr_gym.sim.mcdpr.MCDPRSim`): wheels
  driven by velocity motors, cables as unilateral forces, tipping from the bases' tilt.

Both keep the same ``state`` dict (arrays with a leading env axis for the kinematic robot):
``bases (…, 4, 3)`` [m, rad], ``base_speeds (…, 4, 2)`` [m/s, rad/s], ``ee``, ``ee_velocity
(…, 3)`` [m, m/s], ``tensions (…, 8)`` [N], ``gamma (…, 2)`` (γ_k, γ_s), ``tipped (…)``,
``wrench_ok (…)`` (the model's eq. 7 at the state; PyBullet: at the commanded end-effector
position) and the :class:`CableState` ``cs``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mcdpr_gym.config import RobotConfig
from mcdpr_gym.envs.core import EnvConfig, indices
from mcdpr_gym.model.indices import cable_state
from mcdpr_gym.model.statics import batched_tensions
from mcdpr_gym.scenario import Scenario

EE_LEAD = 0.2  # the commanded end-effector position stays within this of the cube [m]


def axle_offset(robot: RobotConfig) -> float:
    """How far [m] the base frame origin (the column) lies ahead of the driven wheels' axle
    (:attr:`mcdpr_gym.config.RobotConfig.axle_offset`)."""
    return robot.axle_offset


def unicycle(bases: np.ndarray, speed: np.ndarray, turn: np.ndarray, dt: float, d: float
             ) -> np.ndarray:
    """Base poses after ``dt`` [s] of differential drive: the axle centre moves at ``speed``
    [m/s] along the heading while the heading turns at ``turn`` [rad/s]; the frame origin is
    ``d`` [m] ahead of the axle. Exact for constant commands."""
    x_axle = bases[..., 0] - d * np.cos(bases[..., 2])
    y_axle = bases[..., 1] - d * np.sin(bases[..., 2])
    th0, th1 = bases[..., 2], bases[..., 2] + turn * dt
    small = np.abs(turn * dt) < 1e-9
    w = np.where(small, 1.0, turn)
    dx = np.where(small, speed * dt * np.cos(th0), speed / w * (np.sin(th1) - np.sin(th0)))
    dy = np.where(small, speed * dt * np.sin(th0), speed / w * (np.cos(th0) - np.cos(th1)))
    th1 = np.angle(np.exp(1j * th1))
    return np.stack([x_axle + dx + d * np.cos(th1), y_axle + dy + d * np.sin(th1), th1], axis=-1)


class KinematicRobot:
    """``n`` MCDPRs on the NumPy model, stepped in one batched call."""

    def __init__(self, n: int, robot: RobotConfig, cfg: EnvConfig) -> None:
        self.n, self.robot, self.cfg = n, robot, cfg
        self._d = axle_offset(robot)
        self.bases = np.zeros((n, 4, 3))
        self.base_speeds = np.zeros((n, 4, 2))
        self.ee = np.zeros((n, 3))
        self.ee_velocity = np.zeros((n, 3))

    def place(self, i: np.ndarray, bases: np.ndarray, ee: np.ndarray) -> None:
        """Put robots ``i`` at rest at ``bases (k, 4, 3)``, ``ee (k, 3)``."""
        self.bases[i], self.ee[i] = bases, ee
        self.base_speeds[i] = 0.0
        self.ee_velocity[i] = 0.0

    def advance(self, speed: np.ndarray, turn: np.ndarray, ee_velocity: np.ndarray) -> None:
        """One env step of commands ``speed, turn (n, 4)``, ``ee_velocity (n, 3)``."""
        dt = self.cfg.control_dt
        self.bases = unicycle(self.bases, speed, turn, dt, self._d)
        self.base_speeds = np.stack([speed, turn], axis=-1)
        self.ee = self.ee + ee_velocity * dt
        self.ee_velocity = np.array(ee_velocity, dtype=float)

    def state(self) -> dict[str, Any]:
        cs = cable_state(self.bases, self.ee, self.robot)
        tensions, ok = batched_tensions(cs.u, cs.c0, cs.C, self.robot)
        return {"bases": self.bases.copy(), "base_speeds": self.base_speeds.copy(),
                "ee": self.ee.copy(), "ee_velocity": self.ee_velocity.copy(),
                "tensions": tensions, "gamma": indices(cs, self.robot), "tipped": ~ok,
                "wrench_ok": ok, "cs": cs}


class BulletRobot:
    """One MCDPR in PyBullet (imported on first use: the kinematic envs need no PyBullet)."""

    SETTLE_S = 0.2  # the cube settles on its cables this long at reset [s]

    def __init__(self, robot: RobotConfig, cfg: EnvConfig) -> None:
        self.robot, self.cfg = robot, cfg
        self.sim: Any = None
        self.P_cmd = np.zeros(3)

    def place(self, scenario: Scenario) -> None:
        """Build ``scenario`` and let the cube settle on its cables."""
        if self.sim is None:
            from mcdpr_gym.sim.mcdpr import MCDPRSim

            self.sim = MCDPRSim(scenario, self.robot, timestep=1.0 / self.cfg.physics_hz)
        else:
            self.sim.build(scenario)
        self.P_cmd = np.asarray(scenario.ee_start, dtype=float).copy()
        self.sim.step(self.P_cmd, round(self.SETTLE_S * self.cfg.physics_hz))

    def advance(self, speed: np.ndarray, turn: np.ndarray, ee_velocity: np.ndarray) -> None:
        """One env step: wheels towards ``speed, turn (4,)``, the commanded end-effector
        position moved by ``ee_velocity (3,)`` [m/s] (and kept within :data:`EE_LEAD` of the
        cube, so that a blocked cube does not wind the command up)."""
        sim = self.sim
        ee, before = sim.ee_position(), self.P_cmd
        self.P_cmd = np.clip(self.P_cmd + ee_velocity * self.cfg.control_dt, ee - EE_LEAD,
                             ee + EE_LEAD)
        sim.drive(speed, turn)
        sim.step(self.P_cmd, self.cfg.substeps, P_from=before)

    def state(self) -> dict[str, Any]:
        sim = self.sim
        bases, ee = sim.base_poses(), sim.ee_position()
        cs, gamma = sim.model_state(bases, ee)  # compiled (MCDPR_KERNELS=numpy: the NumPy model)
        ok = np.bool_(sim.feasible)  # eq. 7 at the commanded position, from the feed-forward
        tipped = bool(np.any(sim.tilts() > np.radians(self.cfg.tip_angle_deg)))
        return {"bases": bases, "base_speeds": sim.base_speeds(), "ee": ee,
                "ee_velocity": sim.ee_velocity(), "tensions": sim.tensions.copy(),
                "gamma": gamma, "tipped": np.bool_(tipped), "wrench_ok": ok,
                "cs": cs}

    def render(self, width: int, height: int) -> np.ndarray:
        return self.sim.render(width, height)

    def close(self) -> None:
        if self.sim is not None:
            self.sim.close()
            self.sim = None
