"""The MCDPR in PyBullet: four bases that can tip, an end-effector cube, obstacles, and cables
as unilateral forces.

Cables are never rigid constraints (that would hide tipping): before every physics step each
cable pulls its exit point ``A_ij`` (on the base's column) and its anchor ``B_ij`` (a corner of
the cube, which may rotate in the physics) towards each other with tension

``t = clip(t_ff + K_LENGTH·(l − l_cmd) + D_LENGTH·dl/dt, t_min, t_max)``,

where ``t_ff`` is the model's tension distribution (:func:`mcdpr_gym.model.statics.
tension_distribution`) at the commanded end-effector position ``P_cmd`` and the bases' current
poses, ``l_cmd`` the lengths from the actual exit points to the anchors at ``P_cmd`` (a loaded
base leans a little on its contacts), and ``l`` the simulated lengths.
Units: metres, seconds, newtons, radians.
"""

from __future__ import annotations

import numpy as np

from mcdpr_gym.config import RobotConfig
from mcdpr_gym.model.indices import cable_state
from mcdpr_gym.model.statics import tension_distribution
from mcdpr_gym.scenario import Scenario
from mcdpr_gym.sim.bullet import BulletWorld, rotation_matrix

K_LENGTH = 400.0  # cable-length feedback gain [N/m]: ~60 rad/s with the 0.4 kg cube
D_LENGTH = 8.0  # cable-length-rate feedback gain [N·s/m]: about critically damped
EE_INERTIA = 1.0e3  # rotational inertia of the cube [kg·m²]: the model's translation-only
# end-effector (its cable moments are not balanced, so a light cube would spin)


def base_name(j: int) -> str:
    return f"base{j}"


class MCDPRSim:
    """A scenario built in a :class:`BulletWorld`, with cable forces towards ``P_cmd``."""

    def __init__(self, scenario: Scenario, robot: RobotConfig, timestep: float = 1.0 / 240.0
                 ) -> None:
        self.robot = robot
        self.world = BulletWorld(timestep=timestep, gravity=robot.gravity)
        for q, (x, y, r, h) in enumerate(np.asarray(scenario.obstacles, dtype=float)):
            self.world.add_cylinder(f"obstacle{q}", x, y, r, h)
        for j, pose in enumerate(np.asarray(scenario.bases_start, dtype=float)):
            self.world.add_base(base_name(j), pose, robot)
        self.world.add_box("ee", np.asarray(scenario.ee_start, dtype=float), robot.ee_size,
                           robot.ee_mass, inertia=EE_INERTIA)
        self.tensions = np.zeros(8)
        self._prev_length: np.ndarray | None = None

    # -- state ----------------------------------------------------------------------------
    def base_poses(self) -> np.ndarray:
        """Base poses ``(4, 3)``: frame origin x, y [m] and heading θ [rad] (yaw)."""
        out = np.empty((4, 3))
        for j in range(4):
            origin, quat = self.world.frame(base_name(j))
            R = rotation_matrix(quat)
            out[j] = origin[0], origin[1], np.arctan2(R[1, 0], R[0, 0])
        return out

    def ee_position(self) -> np.ndarray:
        return self.world.frame("ee")[0]

    def tilts(self) -> np.ndarray:
        """Tilt of every base [rad] (0 upright)."""
        return np.array([self.world.tilt(base_name(j)) for j in range(4)])

    def cable_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Exit points ``A (8, 3)`` and anchors ``B (8, 3)`` in the world [m], from the bodies'
        actual poses (tilted bases, rotated cube included)."""
        A = np.empty((8, 3))
        for j in range(4):
            origin, quat = self.world.frame(base_name(j))
            R = rotation_matrix(quat)
            for i, h in enumerate(self.robot.exit_heights):
                A[2 * j + i] = origin + R @ np.array([0.0, 0.0, h])
        P, quat = self.world.frame("ee")
        B = P + self.robot.anchors @ rotation_matrix(quat).T
        return A, B

    # -- cables ---------------------------------------------------------------------------
    def cable_forces(self, P_cmd: np.ndarray) -> np.ndarray:
        """Tensions ``(8,)`` [N] for this step, towards ``P_cmd (3,)``; applies the forces."""
        robot = self.robot
        A, B = self.cable_points()
        vec = A - B
        length = np.linalg.norm(vec, axis=-1)
        u = vec / length[:, None]
        P_cmd = np.asarray(P_cmd, dtype=float)
        cmd = cable_state(self.base_poses(), P_cmd, robot)
        t_ff = tension_distribution(cmd.u, cmd.c0, cmd.C, robot).tensions
        # commanded lengths from the actual exit points (a loaded base leans a little)
        _, quat = self.world.frame("ee")
        l_cmd = np.linalg.norm(A - (P_cmd + robot.anchors @ rotation_matrix(quat).T), axis=-1)
        rate = np.zeros(8) if self._prev_length is None else \
            (length - self._prev_length) / self.world.timestep
        self._prev_length = length
        t = np.clip(t_ff + K_LENGTH * (length - l_cmd) + D_LENGTH * rate,
                    robot.t_min, robot.t_max)
        for k in range(8):
            self.world.apply_force("ee", t[k] * u[k], B[k])
            self.world.apply_force(base_name(k // 2), -t[k] * u[k], A[k])
        self.tensions = t
        return t

    def step(self, P_cmd: np.ndarray, n: int = 1) -> None:
        """``n`` physics steps with the cables pulling towards ``P_cmd``."""
        for _ in range(n):
            self.cable_forces(P_cmd)
            self.world.step()

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> MCDPRSim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
