"""The MCDPR in PyBullet: four bases that can tip, an end-effector cube, obstacles, and cables
as unilateral forces.

Cables are never rigid constraints (that would hide tipping): before every physics step each
cable pulls its exit point ``A_ij`` (on the base's column) towards its anchor ``B_ij`` (a corner
of the cube), and the cube along the same line, with tension

``t = clip(t_ff + clip(K_LENGTH·e + D_LENGTH·de/dt, ±FB_LIMIT), t_min, t_max)``,
``e = l − l_cmd``,

where ``t_ff`` is the model's feed-forward at the commanded end-effector position ``P_cmd`` and
the bases' current poses (:meth:`MCDPRSim.feedforward`: the closed-form tensions, or the closest
to them that keep every base :data:`FF_MARGIN` from tipping), ``l_cmd`` the lengths from the
actual exit points to the anchors at ``P_cmd`` (a loaded base leans a little on its contacts),
and ``l`` the simulated lengths. The length feedback is bounded by :data:`FB_LIMIT`.

The end-effector is the model's: a point that translates and does not turn (eq. 1's wrench has
the three force rows only; docs/model.md). The cables' forces on the cube act through its
centre, so they give it no moment. Applied at the corners, their unbalanced moments turned the
cube: 178° in 68 s of a narrow scenario's plan (515008, docs/env.md "The cube does not turn"),
which crossed the cables and lost the end-effector. Units: metres, seconds, newtons, radians.

Both the per-step cable forces and the feed-forward run as compiled kernels
(:mod:`mcdpr_gym.sim.force_kernels`: each physics step reads the five bodies' poses once, calls
one kernel and applies one force and one torque per body); ``MCDPR_KERNELS=numpy`` runs the
NumPy reference below instead (16 point forces, the feed-forward's LPs in HiGHS).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from mcdpr_gym.config import RobotConfig
from mcdpr_gym.model.indices import CableState, cable_state
from mcdpr_gym.model.kernels import enabled as kernels_enabled
from mcdpr_gym.model.kinematics import gamma_k, jacobian
from mcdpr_gym.model.statics import closed_form_upright, upright_tensions
from mcdpr_gym.model.tipping import gamma_s
from mcdpr_gym.scenario import Scenario
from mcdpr_gym.sim import force_kernels as fk
from mcdpr_gym.sim.bullet import BulletWorld

K_LENGTH = 400.0  # cable-length feedback gain [N/m]: ~60 rad/s with the 0.4 kg cube
D_LENGTH = 8.0  # length-error-rate feedback gain [N·s/m]: about critically damped
FB_LIMIT = 8.0  # the length feedback adds at most this to a cable's feed-forward tension [N]: an
# unbounded one pulled bases over (docs/env.md, "Plans in PyBullet")
FF_MARGIN = 16.0  # the feed-forward keeps every base this far from tipping where the state
# allows [N·m]: the closed form when it does, else the tensions closest to it that do (two LPs,
# :func:`mcdpr_gym.model.statics.upright_tensions`); measured in docs/env.md
EE_INERTIA = 1.0e3  # rotational inertia of the cube [kg·m²]: large, so that a contact hardly
# turns it either (the cables give it no moment: the module's docstring)


def cable_loop_number(timestep: float, ee_mass: float, stiffest: float = 8.0) -> float:
    """``λ (K_LENGTH·dt² + 2·D_LENGTH·dt) / m`` [-]: the cube's cable loop is stable at the
    physics step ``dt = timestep`` [s] iff this is below 4 (docs/env.md, "The cable loop's
    stability"). ``m = ee_mass`` [kg]; ``λ = stiffest`` [-] is the largest eigenvalue of
    ``Σ_i u_i u_iᵀ`` over the cables' unit vectors: at most 8, for all eight cables along one
    line (a flat formation with the cube low comes close: 7.06 in narrow scenario 515009).

    The loop closes once per physics step, with the length-error rate from differences. Along
    that eigenvector, semi-implicit Euler maps ``(x, dt·v)`` by ``[[1 − b, 1 − a], [−b, 1 − a]]``
    with ``a = λ D dt / m`` and ``b = λ K dt² / m``. Its eigenvalues lie inside the unit circle
    iff ``a < 2`` and ``b + 2a < 4`` (Jury's test); the second implies the first."""
    return stiffest * (K_LENGTH * timestep**2 + 2.0 * D_LENGTH * timestep) / ee_mass


def cable_loop_stable(timestep: float, ee_mass: float) -> bool:
    """Whether the cable loop is stable at the physics step ``timestep`` [s] for a cube of
    ``ee_mass`` [kg] in every geometry (:func:`cable_loop_number` below 4 at ``λ = 8``): above
    100 Hz for the 0.4 kg cube. At 80 Hz a flat formation chattered (the feedback at
    ±FB_LIMIT, the cube at 0.8 m/s while held still) and the end-effector left its reference
    by 5 cm."""
    return cable_loop_number(timestep, ee_mass) < 4.0


OBSTACLE_COLOR = (0.55, 0.55, 0.55, 1.0)
TARGET_COLOR = (0.85, 0.35, 0.2, 1.0)
EE_COLOR = (0.95, 0.75, 0.1, 1.0)


EE = fk.EE  # index of the cube among the bodies (after the four bases)


def base_name(j: int) -> str:
    return f"base{j}"


@dataclass(frozen=True)
class _KernelConstants:
    """The robot's numbers as the kernels take them (contiguous float64)."""

    heights: np.ndarray  # (8,) [m]
    anchors: np.ndarray  # (8, 3) [m]
    contacts: np.ndarray  # (3, 2) [m]
    com: np.ndarray  # (3,) [m]
    f: np.ndarray  # −m_e g (3,) [N]
    base_weight: float  # [N]
    t_min: float  # [N]
    t_max: float  # [N]

    @staticmethod
    def of(robot: RobotConfig) -> _KernelConstants:
        c = np.ascontiguousarray
        return _KernelConstants(
            c(robot.heights, dtype=float), c(robot.anchors, dtype=float),
            c(robot.contacts, dtype=float), c(robot.com_offset, dtype=float),
            c(-robot.ee_weight, dtype=float), float(robot.base_weight), float(robot.t_min),
            float(robot.t_max))


@dataclass
class _Buffers:
    """Arrays the kernels write each physics step (bodies: the four bases, then the cube)."""

    com_poses: np.ndarray = field(default_factory=lambda: np.zeros((5, 7)))  # [m, -]
    origins: np.ndarray = field(default_factory=lambda: np.zeros((5, 3)))  # [m]
    rotations: np.ndarray = field(default_factory=lambda: np.zeros((5, 3, 3)))
    A: np.ndarray = field(default_factory=lambda: np.zeros((8, 3)))  # exit points [m]
    B: np.ndarray = field(default_factory=lambda: np.zeros((8, 3)))  # anchors [m]
    t: np.ndarray = field(default_factory=lambda: np.zeros(8))  # tensions [N]
    u: np.ndarray = field(default_factory=lambda: np.zeros((8, 3)))  # cube → column, unit
    error: np.ndarray = field(default_factory=lambda: np.zeros(8))  # length errors [m]
    force: np.ndarray = field(default_factory=lambda: np.zeros((5, 3)))  # [N]
    torque: np.ndarray = field(default_factory=lambda: np.zeros((5, 3)))  # [N·m]


def cable_tensions(A: np.ndarray, P: np.ndarray, B: np.ndarray, P_cmd: np.ndarray,
                   t_ff: np.ndarray, prev_error: np.ndarray | None, dt: float,
                   robot: RobotConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cable controller in NumPy: tensions ``(8,)`` [N], unit vectors from the cube to the
    columns ``(8, 3)`` and length errors ``(8,)`` [m] for exit points ``A (8, 3)``, the cube at
    ``P (3,)`` with anchors ``B (8, 3)`` [m], the command ``P_cmd (3,)`` [m], the feed-forward
    ``t_ff (8,)`` [N] and the last step's errors (``None``: no damping this step) ``dt`` [s]
    ago (the reference of :func:`~mcdpr_gym.sim.force_kernels.cable_tensions_feedback`)."""
    vec = A - B
    length = np.sqrt(np.einsum("ij,ij->i", vec, vec))
    u = vec / length[:, None]
    # commanded lengths from the actual exit points (a loaded base leans a little)
    d = A - (B - P + P_cmd)
    error = length - np.sqrt(np.einsum("ij,ij->i", d, d))
    rate = np.zeros(8) if prev_error is None else (error - prev_error) / dt
    feedback = np.clip(K_LENGTH * error + D_LENGTH * rate, -FB_LIMIT, FB_LIMIT)
    return np.clip(t_ff + feedback, robot.t_min, robot.t_max), u, error


class MCDPRSim:
    """A scenario built in a :class:`BulletWorld`: bases driven through their wheels, cable
    forces towards the commanded end-effector position ``P_cmd``.

    ``timestep`` [s] is the physics step. :meth:`step` computes the feed-forward tensions once
    (at the bases' poses when it is called) and closes the length loop at every physics step.
    """

    def __init__(self, scenario: Scenario, robot: RobotConfig, timestep: float = 1.0 / 240.0
                 ) -> None:
        self.robot = robot
        if not cable_loop_stable(timestep, robot.ee_mass):
            warnings.warn(f"physics step {timestep:.4g} s with a {robot.ee_mass:g} kg cube: the "
                          "cable loop can be unstable in flat formations (cable_loop_number "
                          f"{cable_loop_number(timestep, robot.ee_mass):.2f} >= 4; docs/env.md, "
                          "\"The cable loop's stability\")", RuntimeWarning, stacklevel=2)
        self.world = BulletWorld(timestep=timestep, gravity=robot.gravity)
        left, right = robot.contacts[1, 1], robot.contacts[2, 1]
        self._track = (float(left), float(right))  # lateral wheel offsets [m]
        self._heights8 = robot.heights  # exit height of each cable [m], (8,)
        self._gains = np.array([timestep, K_LENGTH, D_LENGTH, FB_LIMIT])  # the kernel's
        self._dv = robot.max_wheel_accel * robot.wheel_radius * timestep  # wheel ramp [m/s]
        self._anchor_offsets = robot.anchors
        self._names = [base_name(k // 2) for k in range(8)]
        self._consts = _KernelConstants.of(robot)
        self._buf = _Buffers()
        self.build(scenario)

    def build(self, scenario: Scenario) -> None:
        """(Re)build the world for ``scenario``: obstacles, bases at rest, the cube at
        ``ee_start``."""
        world, robot = self.world, self.robot
        world.clear()
        for q, (x, y, r, h) in enumerate(np.asarray(scenario.obstacles, dtype=float)):
            color = TARGET_COLOR if q == scenario.target_obstacle else OBSTACLE_COLOR
            world.add_cylinder(f"obstacle{q}", x, y, r, h, color=color)
        for j, pose in enumerate(np.asarray(scenario.bases_start, dtype=float)):
            world.add_base(base_name(j), pose, robot)
        world.add_box("ee", np.asarray(scenario.ee_start, dtype=float), robot.ee_size,
                      robot.ee_mass, inertia=EE_INERTIA, color=EE_COLOR)
        self.tensions = np.zeros(8)
        self.feedforward_tensions = np.zeros(8)
        self.feasible = True
        self._prev_error = np.zeros(8)  # the last physics step's length errors [m]
        self._has_prev = False  # ... once there was one
        # wheel ground speeds now, (left, right) per base [m/s], and where they ramp to (plain
        # floats: the ramp runs every physics step)
        self._wheels = [[0.0, 0.0] for _ in range(4)]
        self._wheel_goal = [[0.0, 0.0] for _ in range(4)]
        names = [base_name(j) for j in range(4)] + ["ee"]
        self._ids = [world.bodies[n] for n in names]
        self._com_offsets = np.array([world.com_offset(n) for n in names])
        self._frames_at = -1  # world.version of the frames in self._buf

    # -- state ----------------------------------------------------------------------------
    def _frames(self) -> _Buffers:
        """The bodies' frame origins and rotations now (:attr:`_Buffers.origins`,
        :attr:`_Buffers.rotations`), read once per physics step: with the compiled kernels from
        the centre-of-mass poses, else from :meth:`BulletWorld.pose_matrix`."""
        buf = self._buf
        if self._frames_at == self.world.version:
            return buf
        if kernels_enabled():
            self.world.com_poses(self._ids, buf.com_poses)
            fk.body_frames(buf.com_poses, self._com_offsets, buf.origins, buf.rotations)
        else:
            for k, name in enumerate([base_name(j) for j in range(4)] + ["ee"]):
                buf.origins[k], buf.rotations[k] = self.world.pose_matrix(name)
        self._frames_at = self.world.version
        return buf

    def base_poses(self) -> np.ndarray:
        """Base poses ``(4, 3)``: frame origin x, y [m] and heading θ [rad] (yaw)."""
        f = self._frames()
        R = f.rotations[:4]
        return np.column_stack([f.origins[:4, :2], np.arctan2(R[:, 1, 0], R[:, 0, 0])])

    def base_speeds(self) -> np.ndarray:
        """Forward speed [m/s] of each base's centre of mass along its heading and yaw rate
        [rad/s], ``(4, 2)``."""
        R = self._frames().rotations
        out = np.empty((4, 2))
        for j in range(4):
            v, w = self.world.velocity(base_name(j))
            out[j] = R[j, :, 0] @ v, w[2]
        return out

    def ee_position(self) -> np.ndarray:
        return self._frames().origins[EE].copy()

    def ee_velocity(self) -> np.ndarray:
        return self.world.velocity("ee")[0]

    def tilts(self) -> np.ndarray:
        """Tilt of every base [rad] (0 upright)."""
        return np.arccos(np.clip(self._frames().rotations[:4, 2, 2], -1.0, 1.0))

    def model_state(self, bases: np.ndarray, P: np.ndarray) -> tuple[CableState, np.ndarray]:
        """The model's :class:`CableState` at base poses ``bases (4, 3)`` [m, rad] and the cube
        at ``P (3,)`` [m], and its indices ``(γ_k, γ_s)`` ``(2,)`` (compiled:
        :func:`~mcdpr_gym.sim.force_kernels.model_state`)."""
        robot = self.robot
        if not kernels_enabled():
            cs = cable_state(bases, P, robot)
            return cs, np.array([gamma_k(jacobian(cs.u)),
                                 gamma_s(cs.c0, cs.C, robot.t_min, robot.t_max)])
        k = self._consts
        a, l, u = np.empty((8, 3)), np.empty((8, 3)), np.empty((8, 3))
        length, c0, C = np.empty(8), np.empty((4, 3)), np.empty((4, 3, 2))
        gk, gs = fk.model_state(np.ascontiguousarray(bases, dtype=float),
                                np.ascontiguousarray(P, dtype=float), k.heights, k.anchors,
                                k.contacts, k.com, k.base_weight, k.t_min, k.t_max, a, l,
                                length, u, c0, C)
        return CableState(a=a, l=l, length=length, u=u, c0=c0, C=C), np.array([gk, gs])

    def cable_points(self) -> tuple[np.ndarray, np.ndarray]:
        """Exit points ``A (8, 3)`` and anchors ``B (8, 3)`` in the world [m], from the bodies'
        actual poses (tilted bases, rotated cube included)."""
        A, _, B = self._cable_geometry()
        return A, B

    def _cable_geometry(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``A (8, 3)``, the cube's centre ``P (3,)`` and ``B (8, 3)`` [m]."""
        f = self._frames()
        A = np.repeat(f.origins[:4], 2, axis=0) + self._heights8[:, None] * \
            np.repeat(f.rotations[:4, :, 2], 2, axis=0)
        P = f.origins[EE].copy()
        return A, P, P + self._anchor_offsets @ f.rotations[EE].T

    # -- actuation ------------------------------------------------------------------------
    def drive(self, speed: np.ndarray, turn: np.ndarray, ramp: bool = True) -> None:
        """Differential drive: forward ``speed (4,)`` [m/s] and ``turn (4,)`` rate [rad/s] per
        base, turned into wheel ground speeds ``v − ω·y_wheel``; :meth:`step` ramps the wheels
        towards them at ``RobotConfig.max_wheel_accel`` (the motors' ramp; a tall base jerked
        to speed would tip). ``ramp=False`` sets the motors to them at once (for a bare-physics
        benchmark)."""
        left, right = self._track
        v, w = np.asarray(speed, dtype=float), np.asarray(turn, dtype=float)
        self._wheel_goal = np.column_stack([v - w * left, v - w * right]).tolist()
        if not ramp:
            self._wheels = [list(g) for g in self._wheel_goal]
            self.world.set_wheels(self._ids, [0, 1, 2, 3], self._wheels)

    def _ramp_wheels(self) -> None:
        """One physics step of the wheels' ramp towards :meth:`drive`'s speeds; the motors of
        the bases whose wheels changed get their new speeds."""
        dv, moving = self._dv, []
        for j, (now, goal) in enumerate(zip(self._wheels, self._wheel_goal, strict=True)):
            if now != goal:
                for k in (0, 1):
                    gap = goal[k] - now[k]
                    now[k] = goal[k] if abs(gap) <= dv else now[k] + (dv if gap > 0 else -dv)
                moving.append(j)
        if moving:
            self.world.set_wheels(self._ids, moving, self._wheels)

    def feedforward(self, P_cmd: np.ndarray) -> np.ndarray:
        """The model's tension distribution ``(8,)`` [N] at ``P_cmd`` and the bases' current
        poses, at least :data:`FF_MARGIN` from tipping where the state allows; sets
        :attr:`feasible` (False: no equilibrium without tipping, per the model)."""
        P_cmd = np.ascontiguousarray(P_cmd, dtype=float)
        if kernels_enabled():
            k, t = self._consts, np.empty(8)
            margin = fk.feedforward_tensions(self.base_poses(), P_cmd, k.heights, k.anchors,
                                             k.contacts, k.com, k.base_weight, k.f, k.t_min,
                                             k.t_max, FF_MARGIN, t)
            self.feasible = bool(margin > 0.0)
            return t
        cmd = cable_state(self.base_poses(), P_cmd, self.robot)
        t_ref, ok = closed_form_upright(cmd.u, cmd.c0, cmd.C, self.robot, FF_MARGIN)
        if bool(ok):
            self.feasible = True
            return t_ref
        t, margin = upright_tensions(cmd.u, cmd.c0, cmd.C, self.robot, t_ref, FF_MARGIN)
        self.feasible = margin > 0.0
        return t

    def cable_forces(self, P_cmd: np.ndarray, t_ff: np.ndarray | None = None) -> np.ndarray:
        """Tensions ``(8,)`` [N] for this physics step, towards ``P_cmd (3,)``; applies the
        forces. ``t_ff`` defaults to :meth:`feedforward` at ``P_cmd``. The damping acts on the
        rate of the length error, so that cables paid out or reeled in at the commanded rate
        carry no extra tension."""
        P_cmd = np.ascontiguousarray(P_cmd, dtype=float)
        t_ff = self.feedforward(P_cmd) if t_ff is None else np.ascontiguousarray(t_ff, float)
        if kernels_enabled():
            return self._cable_forces_compiled(P_cmd, P_cmd, 1.0, t_ff)
        return self._cable_forces_numpy(P_cmd, t_ff)

    def _cable_forces_compiled(self, P_from: np.ndarray, P_to: np.ndarray, s: float,
                               t_ff: np.ndarray) -> np.ndarray:
        """:meth:`cable_forces` towards ``P_from + s (P_to − P_from)`` with the kernel
        :func:`~mcdpr_gym.sim.force_kernels.substep_cable_wrenches`: one pose read per body,
        one force and one torque applied per body."""
        buf, k, world = self._buf, self._consts, self.world
        world.com_poses(self._ids, buf.com_poses)
        fk.substep_cable_wrenches(
            buf.com_poses, self._com_offsets, k.heights, k.anchors, P_from, P_to, s, t_ff,
            self._prev_error, self._has_prev, self._gains, k.t_min, k.t_max, buf.origins,
            buf.rotations, buf.A, buf.B, buf.t, buf.u, buf.error, buf.force, buf.torque)
        self._frames_at = world.version
        world.apply_wrenches(self._ids, buf.force, buf.torque, buf.com_poses)
        self._prev_error, buf.error = buf.error, self._prev_error
        self._has_prev = True
        self.tensions = buf.t.copy()
        return self.tensions

    def _cable_forces_numpy(self, P_cmd: np.ndarray, t_ff: np.ndarray) -> np.ndarray:
        """:meth:`cable_forces` in NumPy (:func:`cable_tensions`), 16 point forces: the
        reference of the kernels."""
        A, P, B = self._cable_geometry()
        prev = self._prev_error if self._has_prev else None
        t, u, self._prev_error = cable_tensions(A, P, B, P_cmd, t_ff, prev, self.world.timestep,
                                                self.robot)
        self._has_prev = True
        f = (t[:, None] * u).tolist()
        fb = (-t[:, None] * u).tolist()
        A, centre = A.tolist(), P.tolist()
        apply = self.world.apply_force
        for k in range(8):
            apply("ee", f[k], centre)  # through the cube's centre: no moment
            apply(self._names[k], fb[k], A[k])
        self.tensions = t
        return t

    def step(self, P_cmd: np.ndarray, n: int = 1, P_from: np.ndarray | None = None) -> None:
        """``n`` physics steps with the cables pulling towards ``P_cmd``; with ``P_from`` the
        command moves linearly from there to ``P_cmd`` over the ``n`` steps (no jumps in the
        commanded lengths). The feed-forward tensions are those at ``P_cmd``."""
        P_cmd = np.ascontiguousarray(P_cmd, dtype=float)
        t_ff = self.feedforward(P_cmd)
        self.feedforward_tensions = t_ff  # what the controller aims at; :attr:`tensions` is
        # what it applied last (plus the length feedback, clipped) [N]
        start = P_cmd if P_from is None else np.ascontiguousarray(P_from, dtype=float)
        compiled = kernels_enabled()
        for k in range(n):
            self._ramp_wheels()
            if compiled:
                self._cable_forces_compiled(start, P_cmd, (k + 1) / n, t_ff)
            else:
                self._cable_forces_numpy(start + (k + 1) / n * (P_cmd - start), t_ff)
            self.world.step()

    def render(self, width: int = 320, height: int = 240) -> np.ndarray:
        """An ``(height, width, 3)`` uint8 view of the robot from above and behind, cables
        drawn as lines."""
        centre = np.mean(self.base_poses()[:, :2], axis=0)
        return self.world.render(width, height, np.array([centre[0], centre[1], 0.5]), distance=5.5,
                                 yaw=0.0, pitch=-55.0, lines=self.cable_points())

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> MCDPRSim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
