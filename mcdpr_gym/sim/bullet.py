"""The one module that imports pybullet: a physics world per instance, bodies by name.

Each :class:`BulletWorld` owns its own ``BulletClient`` in DIRECT mode (headless), so many worlds
live in one process; bodies are addressed by name, and the whole physics state can be saved and
restored (microseconds, for resets). Units: metres, kilograms, seconds, newtons, radians.

Bodies built here (primitives, no URDF files):

* ``add_base``: a mobile base as one rigid body whose collision shape is three small spheres at
  the wheel contacts (caster, left, right) of :class:`~mcdpr_gym.config.RobotConfig` plus the
  column as a thin cylinder, mass ``base_mass`` with the centre of mass at ``com_offset``; its
  frame origin is on the column axis at ground level, x along the heading. It can really tip:
  nothing holds it but gravity and friction.
* ``add_cylinder``: a fixed upright cylinder (an obstacle);
* ``add_box``: a free cube (the end-effector).

Cables are not bodies: callers apply unilateral forces with :meth:`BulletWorld.apply_force`
before each :meth:`BulletWorld.step` (PyBullet clears external forces after every step).
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator

import numpy as np
import pybullet
from pybullet_utils import bullet_client

from mcdpr_gym.config import RobotConfig

CONTACT_RADIUS = 0.02  # radius of the spheres at the wheel contacts [m]
COLUMN_RADIUS = 0.03  # radius of the lifting column's collision cylinder [m]
FRICTION = 1.5  # lateral friction of the contacts and the ground [-]


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence the C-level stdout while PyBullet connects (it prints ``argv[0]=``)."""
    try:
        fd = os.dup(1)
    except OSError:  # no stdout to protect
        yield
        return
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), 1)
        try:
            yield
        finally:
            os.dup2(fd, 1)
            os.close(fd)


def quat_from_yaw(theta: float) -> list[float]:
    """Quaternion ``(x, y, z, w)`` of a rotation by ``theta`` [rad] about the vertical."""
    return [0.0, 0.0, float(np.sin(theta / 2)), float(np.cos(theta / 2))]


def rotation_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrix ``(3, 3)`` of quaternion ``(x, y, z, w)`` (PyBullet's order)."""
    x, y, z, w = quat
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def up_vector(quat: np.ndarray) -> np.ndarray:
    """The body's z axis in the world for quaternion ``(x, y, z, w)``."""
    return rotation_matrix(quat)[:, 2]


class BulletWorld:
    """A PyBullet world in DIRECT mode with bodies by name.

    ``timestep`` [s] is the physics step (PyBullet's default 1/240 s, tuned with its 50 solver
    iterations); ``gravity`` [m/s²].
    """

    def __init__(self, timestep: float = 1.0 / 240.0, gravity: float = 9.81) -> None:
        if not timestep > 0:
            raise ValueError(f"timestep = {timestep!r}: expected a positive number of seconds")
        with _quiet_stdout():
            self._p = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        self.timestep = float(timestep)
        self._p.setGravity(0.0, 0.0, -gravity)
        self._p.setTimeStep(self.timestep)
        self.bodies: dict[str, int] = {}
        plane = self._p.createCollisionShape(pybullet.GEOM_PLANE)
        self.bodies["ground"] = self._p.createMultiBody(0.0, plane)
        self._p.changeDynamics(self.bodies["ground"], -1, lateralFriction=FRICTION)

    # -- building -------------------------------------------------------------------------
    def _name(self, name: str) -> str:
        if name in self.bodies:
            raise ValueError(f"body {name!r}: already exists")
        return name

    def add_cylinder(self, name: str, x: float, y: float, radius: float, height: float) -> int:
        """A fixed upright cylinder standing on the ground [m]."""
        p, name = self._p, self._name(name)
        shape = p.createCollisionShape(pybullet.GEOM_CYLINDER, radius=radius, height=height)
        body = p.createMultiBody(0.0, shape, basePosition=[x, y, height / 2])
        self.bodies[name] = body
        return body

    def add_box(self, name: str, position: np.ndarray, size: float, mass: float,
                inertia: float | None = None) -> int:
        """A free cube of side ``size`` [m] and ``mass`` [kg] centred at ``position``;
        ``inertia`` [kg·m²] overrides its rotational inertia (all three axes)."""
        p, name = self._p, self._name(name)
        shape = p.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[size / 2] * 3)
        body = p.createMultiBody(mass, shape, basePosition=list(map(float, position)))
        if inertia is not None:
            p.changeDynamics(body, -1, localInertiaDiagonal=[float(inertia)] * 3)
        self.bodies[name] = body
        return body

    def add_base(self, name: str, pose: np.ndarray, robot: RobotConfig) -> int:
        """A mobile base at ``pose = (x, y, θ)`` [m, rad] resting on its three contacts."""
        p, name = self._p, self._name(name)
        r = CONTACT_RADIUS
        contacts = [[float(cx), float(cy), r] for cx, cy in robot.contacts]
        h = float(robot.exit_heights[1])
        shape = p.createCollisionShapeArray(
            [pybullet.GEOM_SPHERE] * 3 + [pybullet.GEOM_CYLINDER],
            radii=[r, r, r, COLUMN_RADIUS], lengths=[0.0, 0.0, 0.0, h - 2 * r],
            collisionFramePositions=contacts + [[0.0, 0.0, h / 2 + r]])
        com = [float(c) for c in robot.com_offset]
        body = p.createMultiBody(robot.base_mass, shape,
                                 basePosition=[float(pose[0]), float(pose[1]), 0.0],
                                 baseOrientation=quat_from_yaw(float(pose[2])),
                                 baseInertialFramePosition=com)
        p.changeDynamics(body, -1, lateralFriction=FRICTION, activationState=
                         pybullet.ACTIVATION_STATE_DISABLE_SLEEPING)
        self.bodies[name] = body
        return body

    # -- running --------------------------------------------------------------------------
    def apply_force(self, name: str, force: np.ndarray, point: np.ndarray) -> None:
        """Apply ``force`` [N] at the world ``point`` [m] of body ``name`` for the next step."""
        self._p.applyExternalForce(self.bodies[name], -1, list(map(float, force)),
                                   list(map(float, point)), pybullet.WORLD_FRAME)

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps."""
        for _ in range(n):
            self._p.stepSimulation()

    def frame(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Position [m] and quaternion ``(x, y, z, w)`` of body ``name``'s frame origin (the base
        frame for bases: PyBullet reports the centre of mass, we undo the offset)."""
        body = self.bodies[name]
        pos, quat = self._p.getBasePositionAndOrientation(body)
        local = self._p.getDynamicsInfo(body, -1)[3]  # inertial frame position in the body
        origin, _ = self._p.multiplyTransforms(pos, quat, *self._p.invertTransform(local,
                                                                                  [0, 0, 0, 1]))
        return np.array(origin), np.array(quat)

    def tilt(self, name: str) -> float:
        """Angle [rad] between body ``name``'s z axis and the vertical."""
        _, quat = self.frame(name)
        return float(np.arccos(np.clip(up_vector(quat)[2], -1.0, 1.0)))

    def save_state(self) -> int:
        """Snapshot of the whole physics state (restore with :meth:`restore_state`)."""
        return self._p.saveState()

    def restore_state(self, state: int) -> None:
        self._p.restoreState(stateId=state)

    def close(self) -> None:
        """Disconnect; the world cannot be used afterwards."""
        if self._p is not None:
            with contextlib.suppress(pybullet.error):
                self._p.disconnect()
            self._p = None

    def __enter__(self) -> BulletWorld:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
