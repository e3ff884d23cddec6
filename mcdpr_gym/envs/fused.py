"""The Python side of the fused kinematic step (:mod:`mcdpr_gym.envs.step_kernels`): the arrays
of ``n`` envs and one compiled call per step, for the single kinematic env (``n = 1``) and the
native vector env.

Used unless ``MCDPR_KERNELS=numpy`` (:func:`mcdpr_gym.model.kernels.enabled`, read when the env
is made), which runs the NumPy reference of :mod:`mcdpr_gym.envs.core` and
:class:`~mcdpr_gym.envs.backends.KinematicRobot` instead.

**Threads.** The vector env's batch is spread over numba's threads with ``prange``: ``threads``
(the env's argument), else the environment variable ``MCDPR_THREADS``, else every thread numba
has (``NUMBA_NUM_THREADS``, by default the CPU count), capped at that. ``threads=1`` (or
``MCDPR_THREADS=1``) runs the serial kernel, without numba's thread pool: use it when several
envs run in parallel processes, or when something else already uses the cores. The single env,
and batches under :data:`PARALLEL_MIN_ENVS` envs, always run serially. numba picks its
threading layer itself (``NUMBA_THREADING_LAYER``: ``tbb``, ``omp`` or ``workqueue``; ``omp``
here, whose idle threads are set to sleep rather than spin, :func:`idle_threads_sleep`;
``workqueue`` must not be entered from two Python threads at once).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from mcdpr_gym.config import ConstraintConfig, RobotConfig
from mcdpr_gym.envs import core
from mcdpr_gym.envs.backends import axle_offset
from mcdpr_gym.scenario import Scenario

# Batch.end codes -> core.ending's names (step_kernels.END_*)
END_NAMES = np.array(["", "tipping", *core.COLLISIONS, "cable_length", "success"], dtype=object)
MARGIN_NAMES = (*core.COLLISIONS, "cable_length")  # columns of Batch.margins
END_SUCCESS = len(END_NAMES) - 1  # step_kernels.END_SUCCESS
THREADS_ENV = "MCDPR_THREADS"
PARALLEL_MIN_ENVS = 256  # smaller batches step serially: the thread pool's start costs more
CHUNKS_PER_THREAD = 8  # the parallel step's chunks of envs per thread (scheduled dynamically)


def resolve_threads(threads: int | None) -> int:
    """Threads for the vector env's step: ``threads``, else ``$MCDPR_THREADS``, else all of
    numba's, capped at ``NUMBA_NUM_THREADS``; ``ValueError`` naming the source when not an
    integer ≥ 1."""
    source = "threads"
    if threads is None and os.environ.get(THREADS_ENV, "").strip():
        source, text = THREADS_ENV, os.environ[THREADS_ENV].strip()
        try:
            threads = int(text)
        except ValueError:
            raise ValueError(f"{THREADS_ENV} = {text!r}: expected an integer >= 1") from None
    if threads is None:
        return max_threads()
    if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1:
        raise ValueError(f"{source} = {threads!r}: expected an integer >= 1")
    return min(int(threads), max_threads())


def idle_threads_sleep() -> None:
    """Let numba's OpenMP threads sleep between steps instead of spinning:
    ``OMP_WAIT_POLICY=PASSIVE`` unless the variable is set. GNU OpenMP (numba's ``omp``
    threading layer, the one picked here) reads it when numba first starts its threads, so this
    runs before the first parallel step; by default its idle threads spin for a while after each
    parallel loop, and on a machine whose cores are busy (other processes, the env's own Python
    between steps) the spinning thread takes the core from the ones with work: measured on
    this 2-core machine under load, 1,024 envs stepped at 88,000 env-steps/s spinning (7.6 µs
    CPU per env-step) and at 182,000 sleeping (3.4 µs)."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def max_threads() -> int:
    """numba's thread count, ``NUMBA_NUM_THREADS`` (by default the CPUs)."""
    import numba

    return int(numba.config.NUMBA_NUM_THREADS)  # type: ignore[attr-defined]


def pool_of(scenarios: Sequence[Scenario], goals: Sequence[dict[str, np.ndarray]]) -> Any:
    """The :class:`~mcdpr_gym.envs.step_kernels.Pool` of ``scenarios`` (their goals of
    :func:`~mcdpr_gym.envs.mcdpr_v0.scenario_goals`): obstacle lists padded to one length, the
    real count kept (padding rows are never read)."""
    from mcdpr_gym.envs.step_kernels import Pool

    q = max(1, max(len(s.obstacles) for s in scenarios))
    obstacles = np.zeros((len(scenarios), q, 4))
    for k, s in enumerate(scenarios):
        obstacles[k, : len(s.obstacles)] = np.asarray(s.obstacles, dtype=float).reshape(-1, 4)

    def stack(values: list[Any]) -> np.ndarray:
        return np.ascontiguousarray(np.stack([np.asarray(v, dtype=float) for v in values]))

    return Pool(obstacles=obstacles,
                n_obstacles=np.array([len(s.obstacles) for s in scenarios], dtype=np.int64),
                arena=stack([s.arena for s in scenarios]),
                bases_start=stack([s.bases_start for s in scenarios]),
                ee_start=stack([s.ee_start for s in scenarios]),
                goal_bases=stack([g["bases"] for g in goals]),
                goal_ee=stack([g["ee"] for g in goals]))


class FusedKinematic:
    """``n`` kinematic MCDPRs whose step (motion, model, margins, goals, end, reward,
    observation) is one compiled call; the state and the last step's outputs are the arrays of
    :attr:`batch` (a :class:`~mcdpr_gym.envs.step_kernels.Batch`)."""

    def __init__(self, n: int, robot: RobotConfig, limits: ConstraintConfig,
                 cfg: core.EnvConfig, goal_conditioned: bool, threads: int = 1) -> None:
        from mcdpr_gym.envs import step_kernels as sk

        self._sk = sk
        self.n, self.threads = int(n), resolve_threads(int(threads))  # capped: NUMBA_NUM_THREADS
        self.params = sk.Params(
            dt=float(cfg.control_dt), axle=axle_offset(robot),
            max_base_speed=float(robot.max_base_speed), max_turn_rate=float(robot.max_turn_rate),
            max_ee_speed=float(robot.max_ee_speed), t_min=float(robot.t_min),
            t_max=float(robot.t_max), base_weight=float(robot.base_weight),
            r_m=float(robot.base_radius), L_m=float(limits.L_m), L_c=float(limits.L_c),
            l_min=float(limits.l_min), l_max=float(limits.l_max),
            cutoff=float(limits.L_c + core.MARGIN_CUTOFF), margin_band=float(cfg.margin_band),
            gamma_ref=float(cfg.gamma_ref), horizon=float(cfg.horizon),
            goal_tol=float(cfg.goal_tolerance), ee_goal_tol=float(cfg.ee_goal_tolerance),
            n_near=int(cfg.n_near), goal_conditioned=bool(goal_conditioned))
        c = np.ascontiguousarray
        self.robot_arrays = sk.RobotArrays(
            heights=c(robot.heights, dtype=float), anchors=c(robot.anchors, dtype=float),
            contacts=c(robot.contacts, dtype=float),
            com=c(np.asarray(robot.com_offset, dtype=float)),
            half=c(np.full(3, 0.5 * robot.ee_size)), f=c(-robot.ee_weight, dtype=float),
            weights=c([cfg.weights[k] for k in core.REWARD_TERMS], dtype=float))
        n, dim = self.n, cfg.obs_dim(goal_conditioned)
        z = np.zeros
        self.batch = sk.Batch(
            actions=z((n, core.ACTION_DIM)), restart=z(n, dtype=bool),
            scenario=z(n, dtype=np.int64), bases=z((n, 4, 3)), base_speeds=z((n, 4, 2)),
            ee=z((n, 3)), ee_velocity=z((n, 3)), distance=z(n), tensions=z((n, 8)),
            gamma=z((n, 2)), wrench_ok=z(n, dtype=bool), margins=z((n, 5)),
            potential=z((n, 3)), start_potential=z((n, 3)),
            terms=z((n, len(core.REWARD_TERMS))), reward=z(n), success=z(n, dtype=bool),
            end=z(n, dtype=np.int64), obs=z((n, dim), dtype=np.float32),
            achieved=z((n, 11), dtype=np.float32), desired=z((n, 11), dtype=np.float32))
        self.pool: Any = None

    def set_pool(self, pool: Any) -> None:
        """The scenarios the envs run (a :class:`~mcdpr_gym.envs.step_kernels.Pool`)."""
        self.pool = pool

    def step(self, actions: np.ndarray | None, restart: np.ndarray, hold: bool = False) -> None:
        """One step of every env: those with ``restart`` go to their scenario's start (set
        :attr:`batch`'s ``scenario`` first), the others move by ``actions (n, 11)`` (checked,
        in [-1, 1]; ``None``: keep the last) — or, with ``hold``, stay as they are, outputs
        included (a partial reset); then all are evaluated."""
        b = self.batch
        if actions is not None:
            b.actions[...] = actions
        b.restart[...] = restart
        self._call(self.threads > 1 and self.n >= PARALLEL_MIN_ENVS, hold)

    def _call(self, parallel: bool, hold: bool = False) -> None:
        b, args = self.batch, (self.params, self.robot_arrays, self.pool)
        if parallel:
            idle_threads_sleep()
            import numba

            numba.set_num_threads(self.threads)
            # a few chunks per thread, handed out one at a time: a thread the OS holds back
            # (other processes on the cores) takes fewer, instead of the others waiting for it
            chunk = max(1, -(-self.n // (CHUNKS_PER_THREAD * self.threads)))
            before = numba.set_parallel_chunksize(1)
            try:
                self._sk.step_parallel(*args, b, core.OBS_LIMIT, hold, chunk)
            finally:
                numba.set_parallel_chunksize(before)
        else:
            self._sk.step_serial(*args, b, core.OBS_LIMIT, hold)

    def evaluate_measured(self, state: dict[str, Any], action: np.ndarray | None,
                          restart: bool) -> None:
        """The PyBullet env's step outputs (margins, goals, end, reward terms, reward,
        observation into :attr:`batch`, env 0) for a ``state`` it measured (the backends' state
        dict: poses, speeds, tensions, γ, ``wrench_ok``, ``tipped``) after ``action (11,)``;
        ``restart``: the episode's first state (its potentials the start's). One compiled call,
        :func:`~mcdpr_gym.envs.step_kernels.evaluate_measured`; the NumPy reference is
        :mod:`mcdpr_gym.envs.core`'s functions (``MCDPR_KERNELS=numpy``)."""
        b = self.batch
        b.bases[0], b.base_speeds[0] = state["bases"], state["base_speeds"]
        b.ee[0], b.ee_velocity[0] = state["ee"], state["ee_velocity"]
        b.tensions[0], b.gamma[0] = state["tensions"], state["gamma"]
        b.wrench_ok[0], b.restart[0] = bool(state["wrench_ok"]), restart
        if action is not None:
            b.actions[0] = action
        self._sk.evaluate_measured(self.params, self.robot_arrays, self.pool, b, core.OBS_LIMIT,
                                   bool(state["tipped"]))

    # -- what the envs read ------------------------------------------------------------------
    def state(self, i: int | slice = slice(None)) -> dict[str, np.ndarray]:
        """The backends' state dict (copies; no ``cs``) of env ``i`` or of all."""
        b = self.batch
        ok = b.wrench_ok[i].copy()
        return {"bases": b.bases[i].copy(), "base_speeds": b.base_speeds[i].copy(),
                "ee": b.ee[i].copy(), "ee_velocity": b.ee_velocity[i].copy(),
                "tensions": b.tensions[i].copy(), "gamma": b.gamma[i].copy(),
                "tipped": ~ok, "wrench_ok": ok}

    def margins(self, i: int | slice = slice(None)) -> dict[str, np.ndarray]:
        """The margins [m] of core.margins by name (the columns of a copy)."""
        m = self.batch.margins[i].copy()  # one copy; the names are its columns
        return {name: m[..., k] for k, name in enumerate(MARGIN_NAMES)}

    def terms(self, i: int | slice = slice(None)) -> dict[str, np.ndarray]:
        """The reward terms of core.reward_terms by name (the columns of a copy)."""
        t = self.batch.terms[i].copy()
        return {name: t[..., k] for k, name in enumerate(core.REWARD_TERMS)}

    def endings(self, i: int | slice = slice(None)) -> np.ndarray:
        """core.ending's names (object array, or one str for an int ``i``)."""
        return END_NAMES[self.batch.end[i]]


def warm_up(parallel: bool = False, measured: bool = False) -> float:
    """Load (or compile, on a cold cache) the serial step driver, with ``parallel`` the
    ``prange`` one too, with ``measured`` the PyBullet env's evaluation (and not the serial step
    driver), with tiny inputs of the types the envs pass (one specialisation serves every env:
    the types do not depend on the settings); returns the seconds it took (0 once done in this
    process)."""
    wanted: set[object] = {"measured"} if measured else {False}
    if parallel and max_threads() > 1:
        wanted.add(True)
    if wanted <= _warm:
        return 0.0
    from mcdpr_gym.config import get_preset
    from mcdpr_gym.envs.mcdpr_v0 import scenario_goals
    from mcdpr_gym.scenario import scenario_from_seed

    t0 = time.perf_counter()
    preset = get_preset("paper")
    scn = scenario_from_seed(0, preset)
    f = FusedKinematic(2, preset.robot, preset.constraints, core.EnvConfig(), False,
                       min(2, max_threads()))
    f.set_pool(pool_of([scn], [scenario_goals(scn)]))
    f.batch.restart[:] = True
    for mode in wanted - _warm:
        if mode == "measured":
            f._call(False)  # a state to measure
            f.evaluate_measured(f.state(0), None, True)
        else:
            f._call(bool(mode))
            f._call(bool(mode), hold=True)
        _warm.add(mode)
    return time.perf_counter() - t0


_warm: set[object] = set()
