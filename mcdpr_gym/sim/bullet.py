"""The one module that imports pybullet: a physics world per instance, bodies by name.

Each :class:`BulletWorld` owns its own ``BulletClient`` in DIRECT mode (headless), so many worlds
live in one process; bodies are addressed by name, and the whole physics state can be saved and
restored (microseconds, for resets). Units: metres, kilograms, seconds, newtons, radians.

Bodies built here (primitives, no URDF files):

* ``add_base``: a differential-drive base: a chassis with a caster ball and the column, and two
  driven wheels on revolute joints, touching the ground at the contacts (caster, left, right) of
  :class:`~mcdpr_gym.config.RobotConfig`; mass ``base_mass`` with the centre of mass at
  ``com_offset``; its frame origin is on the column axis at ground level, x along the heading.
  It can really tip: nothing holds it but gravity and friction.
* ``add_cylinder``: a fixed upright cylinder (an obstacle);
* ``add_box``: a free cube (the end-effector).

Cables are not bodies: callers apply unilateral forces with :meth:`BulletWorld.apply_force`
before each :meth:`BulletWorld.step` (PyBullet clears external forces after every step).
"""

from __future__ import annotations

import contextlib
import functools
import itertools
import os
from collections.abc import Iterator

import numpy as np

from mcdpr_gym.config import RobotConfig

WHEEL_RADIUS = 0.05  # radius of the driven wheels and of the caster ball [m]
WHEEL_MASS = 1.0  # mass of one driven wheel, part of base_mass [kg]
WHEEL_TORQUE = 20.0  # torque limit of a wheel motor [N·m] (400 N at the ground)
FRICTION = 1.5  # lateral friction of the wheels and the ground [-]
WHEEL_WIDTH = 0.03  # width of a driven wheel [m]
CASTER_FRICTION = 0.1  # friction of the caster ball, which slides where a real caster swivels [-]


@contextlib.contextmanager
def _quiet_fd(target: int) -> Iterator[None]:
    """Silence a C-level stream (1: stdout, 2: stderr) for the block; Python's own exceptions
    still show, after it."""
    try:
        fd = os.dup(target)
    except OSError:  # no such stream to protect
        yield
        return
    with open(os.devnull, "w") as null:
        os.dup2(null.fileno(), target)
        try:
            yield
        finally:
            os.dup2(fd, target)
            os.close(fd)


def _quiet_stdout() -> contextlib.AbstractContextManager[None]:
    """Silence the C-level stdout while PyBullet connects (it prints ``argv[0]=``)."""
    return _quiet_fd(1)


with _quiet_fd(2):  # its import prints "pybullet build time: ..." on stderr, a second line
    import pybullet  # after a command's one-line error
    from pybullet_utils import bullet_client


def quat_from_yaw(theta: float) -> list[float]:
    """Quaternion ``(x, y, z, w)`` of a rotation by ``theta`` [rad] about the vertical."""
    return [0.0, 0.0, float(np.sin(theta / 2)), float(np.cos(theta / 2))]


def quat_from_roll(phi: float) -> list[float]:
    """Quaternion ``(x, y, z, w)`` of a rotation by ``phi`` [rad] about the x axis."""
    return [float(np.sin(phi / 2)), 0.0, 0.0, float(np.cos(phi / 2))]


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


def _draw_segments(img: np.ndarray, p0: np.ndarray, p1: np.ndarray, view: np.ndarray,
                   proj: np.ndarray, samples: int = 200) -> None:
    """Draw world segments ``p0 → p1`` into ``img`` with the camera's ``view`` and ``proj``
    matrices (4×4, acting on column vectors)."""
    h, w = img.shape[:2]
    s = np.linspace(0.0, 1.0, samples)[:, None, None]
    pts = (p0[None] + s * (p1 - p0)[None]).reshape(-1, 3)
    clip = np.c_[pts, np.ones(len(pts))] @ (proj @ view).T
    front = clip[:, 3] > 1e-6
    ndc = clip[front, :2] / clip[front, 3:4]
    x = ((ndc[:, 0] + 1.0) * 0.5 * w).astype(int)
    y = ((1.0 - ndc[:, 1]) * 0.5 * h).astype(int)
    inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    img[y[inside], x[inside]] = (40, 40, 40)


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
        cid = self._p._client
        self._apply = functools.partial(pybullet.applyExternalForce, physicsClientId=cid)
        self._pose = functools.partial(pybullet.getBasePositionAndOrientation,
                                       physicsClientId=cid)
        self._torque = functools.partial(pybullet.applyExternalTorque, physicsClientId=cid)
        self._step = functools.partial(pybullet.stepSimulation, physicsClientId=cid)
        self._motors = functools.partial(pybullet.setJointMotorControlArray,
                                         physicsClientId=cid)
        self.version = 0  # changes whenever the bodies may have moved (step, restore, clear)
        self.timestep = float(timestep)
        self._gravity = float(gravity)
        self.bodies: dict[str, int] = {}
        self._inertial: dict[int, tuple] = {}  # body -> inverse of its inertial frame offset
        self.clear()

    def clear(self) -> None:
        """Remove every body but a new ground plane (the world's settings stay)."""
        p = self._p
        self.version += 1
        p.resetSimulation()
        p.setGravity(0.0, 0.0, -self._gravity)
        p.setTimeStep(self.timestep)
        self.bodies, self._inertial = {}, {}
        plane = p.createCollisionShape(pybullet.GEOM_PLANE)
        self.bodies["ground"] = p.createMultiBody(0.0, plane)
        p.changeDynamics(self.bodies["ground"], -1, lateralFriction=FRICTION)

    # -- building -------------------------------------------------------------------------
    def _name(self, name: str) -> str:
        if name in self.bodies:
            raise ValueError(f"body {name!r}: already exists")
        return name

    def add_cylinder(self, name: str, x: float, y: float, radius: float, height: float,
                     color: tuple[float, ...] = (0.5, 0.5, 0.5, 1.0)) -> int:
        """A fixed upright cylinder standing on the ground [m], RGBA ``color``."""
        p, name = self._p, self._name(name)
        shape = p.createCollisionShape(pybullet.GEOM_CYLINDER, radius=radius, height=height)
        visual = p.createVisualShape(pybullet.GEOM_CYLINDER, radius=radius, length=height,
                                     rgbaColor=list(color))
        body = p.createMultiBody(0.0, shape, visual, basePosition=[x, y, height / 2])
        self.bodies[name] = body
        return body

    def add_box(self, name: str, position: np.ndarray, size: float, mass: float,
                inertia: float | None = None, color: tuple[float, ...] = (0.9, 0.7, 0.1, 1.0)
                ) -> int:
        """A free cube of side ``size`` [m] and ``mass`` [kg] centred at ``position``;
        ``inertia`` [kg·m²] overrides its rotational inertia (all three axes)."""
        p, name = self._p, self._name(name)
        shape = p.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[size / 2] * 3)
        visual = p.createVisualShape(pybullet.GEOM_BOX, halfExtents=[size / 2] * 3,
                                     rgbaColor=list(color))
        body = p.createMultiBody(mass, shape, visual, basePosition=list(map(float, position)))
        if inertia is not None:
            p.changeDynamics(body, -1, localInertiaDiagonal=[float(inertia)] * 3)
        self.bodies[name] = body
        return body

    def hold(self, name: str) -> None:
        """Make body ``name`` static where it is (mass 0: gravity and contacts no longer move
        it)."""
        self._p.changeDynamics(self.bodies[name], -1, mass=0.0)

    def add_base(self, name: str, pose: np.ndarray, robot: RobotConfig) -> int:
        """A differential-drive base at ``pose = (x, y, θ)`` [m, rad] on its three contacts.

        The chassis (the column), two driven wheels (balls of :data:`WHEEL_RADIUS` on revolute
        joints about the base's y axis, touching the ground at the left and right
        ``wheel_contacts``) and a caster (a free ball on a spherical joint at the caster
        contact) together weigh ``base_mass`` with their centre of mass at ``com_offset``.
        Drive it with :meth:`set_wheel_speeds`; it starts with the wheels braked (speed 0).
        """
        p, name = self._p, self._name(name)
        r = WHEEL_RADIUS
        caster, left, right = (np.array([cx, cy, r]) for cx, cy in robot.contacts)
        h = float(robot.exit_heights[1])
        column = [0.0, 0.0, h / 2 + r]
        chassis = p.createCollisionShapeArray(
            [pybullet.GEOM_SPHERE, pybullet.GEOM_CYLINDER], radii=[r, robot.column_radius],
            lengths=[0.0, h - 2 * r], collisionFramePositions=[caster.tolist(), column])
        visual = p.createVisualShapeArray(
            [pybullet.GEOM_SPHERE, pybullet.GEOM_CYLINDER, pybullet.GEOM_CYLINDER],
            radii=[r, robot.column_radius, robot.base_radius], lengths=[0.0, h - 2 * r, 0.02],
            visualFramePositions=[caster.tolist(), column, [0.0, 0.0, 2 * r]],
            rgbaColors=[[0.1, 0.1, 0.1, 1], [0.6, 0.6, 0.65, 1], [0.2, 0.45, 0.8, 1]])
        axle = quat_from_roll(np.pi / 2)  # a cylinder's axis is its z: turn it onto y
        wheel = p.createCollisionShape(pybullet.GEOM_CYLINDER, radius=r, height=WHEEL_WIDTH,
                                       collisionFrameOrientation=axle)
        wheel_visual = p.createVisualShape(pybullet.GEOM_CYLINDER, radius=r, length=WHEEL_WIDTH,
                                           visualFrameOrientation=axle,
                                           rgbaColor=[0.1, 0.1, 0.1, 1])
        m_chassis = robot.base_mass - 2 * WHEEL_MASS
        com = (robot.base_mass * np.asarray(robot.com_offset, dtype=float)
               - WHEEL_MASS * (left + right)) / m_chassis
        body = p.createMultiBody(
            m_chassis, chassis, visual, basePosition=[float(pose[0]), float(pose[1]), 0.0],
            baseOrientation=quat_from_yaw(float(pose[2])), baseInertialFramePosition=com.tolist(),
            linkMasses=[WHEEL_MASS] * 2, linkCollisionShapeIndices=[wheel] * 2,
            linkVisualShapeIndices=[wheel_visual] * 2,
            linkPositions=[left.tolist(), right.tolist()],  # in the base link frame
            linkOrientations=[[0, 0, 0, 1]] * 2, linkInertialFramePositions=[[0, 0, 0]] * 2,
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * 2, linkParentIndices=[0, 0],
            linkJointTypes=[pybullet.JOINT_REVOLUTE] * 2, linkJointAxis=[[0, 1, 0]] * 2)
        p.changeDynamics(body, -1, lateralFriction=CASTER_FRICTION,
                         activationState=pybullet.ACTIVATION_STATE_DISABLE_SLEEPING)
        for link in (0, 1):
            p.changeDynamics(body, link, lateralFriction=FRICTION)
        self.bodies[name] = body
        self.set_wheel_speeds(name, 0.0, 0.0)
        return body

    def set_wheel_speeds(self, name: str, left: float, right: float) -> None:
        """Drive base ``name``'s wheels at ground speeds ``left``, ``right`` [m/s] (velocity
        motors of at most :data:`WHEEL_TORQUE`; 0 brakes)."""
        self._p.setJointMotorControlArray(
            self.bodies[name], [0, 1], pybullet.VELOCITY_CONTROL,
            targetVelocities=[left / WHEEL_RADIUS, right / WHEEL_RADIUS],
            forces=[WHEEL_TORQUE, WHEEL_TORQUE])

    def set_wheels(self, ids: list[int], which: list[int], speeds: list[list[float]]) -> None:
        """:meth:`set_wheel_speeds` of the bases ``ids[k]`` for ``k`` in ``which``, to ground
        speeds ``speeds[k] = (left, right)`` [m/s] (bases by id: the per-physics-step path)."""
        velocity, torques = pybullet.VELOCITY_CONTROL, [WHEEL_TORQUE, WHEEL_TORQUE]
        for k in which:
            left, right = speeds[k]
            self._motors(ids[k], (0, 1), velocity, targetVelocities=(
                left / WHEEL_RADIUS, right / WHEEL_RADIUS), forces=torques)

    def wheel_positions(self, name: str) -> np.ndarray:
        """World positions ``(2, 3)`` [m] of base ``name``'s left and right wheel centres."""
        states = self._p.getLinkStates(self.bodies[name], [0, 1])
        return np.array([s[0] for s in states])

    # -- running --------------------------------------------------------------------------
    def apply_force(self, name: str, force: np.ndarray, point: np.ndarray) -> None:
        """Apply ``force`` [N] at the world ``point`` [m] of body ``name`` for the next step."""
        self._apply(self.bodies[name], -1, force.tolist() if isinstance(force, np.ndarray)
                    else force, point.tolist() if isinstance(point, np.ndarray) else point,
                    pybullet.WORLD_FRAME)

    def apply_wrenches(self, ids: list[int], force: np.ndarray, torque: np.ndarray,
                       com_poses: np.ndarray) -> None:
        """Apply to each body ``ids[k]`` the force ``force[k]`` [N] at its centre of mass
        ``com_poses[k, :3]`` [m] and the torque ``torque[k]`` [N·m] (world frame) for the next
        step: the same wrench as point forces whose resultant and moment about the centre of
        mass these are."""
        f, tq, at = force.tolist(), torque.tolist(), com_poses[:, :3].tolist()
        apply, turn, world = self._apply, self._torque, pybullet.WORLD_FRAME
        for k, body in enumerate(ids):
            apply(body, -1, f[k], at[k], world)
            turn(body, -1, tq[k], world)

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps."""
        self.version += 1
        for _ in range(n):
            self._step()

    def com_poses(self, ids: list[int], out: np.ndarray) -> np.ndarray:
        """Centre-of-mass poses ``(x, y, z, qx, qy, qz, qw)`` [m, -] of bodies ``ids`` (ids of
        :attr:`bodies`) into ``out (len(ids), 7)``, which is returned."""
        chain = itertools.chain.from_iterable
        out.reshape(-1)[:] = list(chain(chain(map(self._pose, ids))))  # one conversion
        return out

    def com_offset(self, name: str) -> np.ndarray:
        """Body ``name``'s centre of mass in its frame [m], ``(3,)`` (what :meth:`frame`
        undoes)."""
        return np.array(self._p.getDynamicsInfo(self.bodies[name], -1)[3], dtype=float)

    def frame(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Position [m] and quaternion ``(x, y, z, w)`` of body ``name``'s frame origin (the base
        frame for bases: PyBullet reports the centre of mass, we undo the offset)."""
        body = self.bodies[name]
        pos, quat = self._pose(body)
        if body not in self._inertial:
            local = self._p.getDynamicsInfo(body, -1)[3]  # inertial frame in the body frame
            self._inertial[body] = self._p.invertTransform(local, [0, 0, 0, 1])
        origin, _ = pybullet.multiplyTransforms(pos, quat, *self._inertial[body])
        return np.array(origin), np.array(quat)

    def pose_matrix(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Frame origin [m] and rotation matrix ``(3, 3)`` of body ``name`` (see :meth:`frame`)."""
        origin, quat = self.frame(name)
        return origin, np.array(pybullet.getMatrixFromQuaternion(quat)).reshape(3, 3)

    def velocity(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """Linear velocity of the centre of mass [m/s] and angular velocity [rad/s] of ``name``."""
        v, w = self._p.getBaseVelocity(self.bodies[name])
        return np.array(v), np.array(w)

    def tilt(self, name: str) -> float:
        """Angle [rad] between body ``name``'s z axis and the vertical."""
        _, quat = self.frame(name)
        return float(np.arccos(np.clip(up_vector(quat)[2], -1.0, 1.0)))

    def save_state(self) -> int:
        """Snapshot of the whole physics state (restore with :meth:`restore_state`)."""
        return self._p.saveState()

    def restore_state(self, state: int) -> None:
        self.version += 1
        self._p.restoreState(stateId=state)

    def render(self, width: int, height: int, target: np.ndarray, distance: float,
               yaw: float = 0.0, pitch: float = -60.0,
               lines: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """An ``(height, width, 3)`` uint8 image from a camera looking at ``target`` [m] from
        ``distance`` [m], ``yaw`` and ``pitch`` [deg] (TinyRenderer: works headless).
        ``lines = (P0, P1)``, two ``(n, 3)`` arrays [m], are drawn as dark segments (the
        renderer has no debug lines)."""
        p = self._p
        view = p.computeViewMatrixFromYawPitchRoll(list(map(float, target)), distance, yaw, pitch,
                                                   0.0, 2)
        proj = p.computeProjectionMatrixFOV(60.0, width / height, 0.05, 100.0)
        img = p.getCameraImage(width, height, view, proj, renderer=pybullet.ER_TINY_RENDERER)[2]
        img = np.asarray(img, dtype=np.uint8).reshape(height, width, 4)[..., :3].copy()
        if lines is not None:
            _draw_segments(img, *lines, np.array(view).reshape(4, 4).T,
                           np.array(proj).reshape(4, 4).T)
        return img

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
