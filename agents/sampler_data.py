"""Training data of the learned RRT sampler: the base paths of many successful searches.

A *training plan* here is the collaborative planner's base search (paper Algorithm 1 with the
adaptive sampler, compiled loop, every vertex with an end-effector witness) on the scenario of
one seed: its root-to-goal path of base configurations ``(V, 4, 2)`` [m] is what a sampler
should propose. (The later stages, end-effector search and timing, do not depend on the
sampler.) Searches stop at a work budget (``max_iterations``) before a generous wall-clock
limit, so the data do not depend on the machine's load.

Format (docs/learning.md, "The sampler's dataset"): every successful search is saved as
``WORK/paths/SEED-DIGEST.npz`` (array ``M (V, 4, 2)`` float64 [m]) as it arrives and journaled
in ``WORK/paths.jsonl`` (resumable: a second run plans nothing again); :func:`build_dataset`
joins them into ``WORK/dataset.npz``:

* ``seeds (S,)`` int64, the scenario seeds (scenario = ``scenario_from_seed(seed, preset)``);
* ``offsets (S + 1,)`` int64: the configurations of path ``s`` are ``M[offsets[s]:offsets[s+1]]``;
* ``M (N, 4, 2)`` float32 [m], every path's configurations, root to goal;
* ``obstacles (S, Q, 3)`` float32 [m] ``(x, y, r)``, ``starts, goals (S, 4, 2)`` float32 [m],
  ``arenas (S, 4)`` float32 [m];
* ``preset`` (a string) and ``command`` (how the data were made).
"""

from __future__ import annotations

import functools
import itertools
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mcdpr_gym.io import write_npz_atomic

MAX_ITERATIONS = 20_000  # work budget of a training search [RRT iterations]
TIME_LIMIT = 60.0  # wall-clock guard of a training search [s] (the budget decides first)


@dataclass(frozen=True)
class PathTask:
    """One training search: the adaptive base search on the scenario of ``seed``."""

    seed: int
    preset: str = "paper"
    max_iterations: int = MAX_ITERATIONS
    time_limit: float = TIME_LIMIT

    @property
    def spec(self) -> dict[str, Any]:
        """The task's identity in the journal."""
        return {"seed": self.seed, "preset": self.preset, "max_iterations": self.max_iterations,
                "time_limit": self.time_limit}


def search_checker(seed: int, preset: str, params: dict[str, Any] | None = None) -> Any:
    """The checker of the collaborative planner's base search on the scenario of ``seed`` (the
    margins and clearance of :func:`planners.collaborative.plan_scenario`), the preset's
    parameters overridden by ``params`` (plan-file names, :meth:`Preset.with_params`)."""
    from mcdpr_gym.config import get_preset
    from mcdpr_gym.scenario import scenario_from_seed
    from planners.collaborative import PlanOptions, planning_checker, with_margins

    options = PlanOptions()
    pre = with_margins(get_preset(preset).with_params(dict(params or {})), options)
    return planning_checker(scenario_from_seed(seed, pre), pre, options)


def _adaptive_rrt(checker: Any, sampler: Any, max_iterations: int) -> Any:
    """The collaborative planner's base search (``adaptive-rrt``, or its sampler replaced by
    ``sampler``) on ``checker`` with a budget of ``max_iterations``."""
    from planners.registry import make_base_planner

    rrt = make_base_planner("adaptive-rrt", checker, checker.preset, sampler)
    rrt.max_iterations = max_iterations
    return rrt


def base_search(seed: int, preset: str, sampler: Any = None, max_iterations: int = MAX_ITERATIONS,
                time_limit: float = TIME_LIMIT, checker: Any = None,
                routes: list[np.ndarray] | None = None) -> tuple[Any, Any, float]:
    """The collaborative planner's base search (``adaptive-rrt``, or its sampler replaced by
    ``sampler``) on the scenario of ``seed`` with ``checker`` (default
    :func:`search_checker`'s), ``routes`` walked into its tree first
    (:attr:`planners.rrt.BaseRRT.routes`): its :class:`planners.rrt.RRTResult`, the checker
    (its counters) and the search's CPU time [s]."""
    checker = checker if checker is not None else search_checker(seed, preset)
    cpu0 = time.process_time()
    rrt = _adaptive_rrt(checker, sampler, max_iterations)
    rrt.routes = routes
    res = rrt.solve(np.random.default_rng(seed), time_limit)
    return res, checker, time.process_time() - cpu0


def run_path_task(task: PathTask) -> dict[str, Any]:
    """A worker's task: one training search; the journal row and, on success, ``M``."""
    res, checker, cpu = base_search(task.seed, task.preset, None, task.max_iterations,
                                    task.time_limit)
    row: dict[str, Any] = {"seed": task.seed, "success": bool(res.success), "error": "",
                           "iterations": int(res.iterations), "cpu_s": cpu,
                           "checks": int(checker.collision_checks)}
    if res.success:
        row["arrays"] = {"M": res.tree.pos[res.path].copy()}
    return row


def path_file(work: Path, task: PathTask) -> Path:
    """Where the path of ``task`` is saved."""
    from mcdpr_gym.execution import spec_digest

    return work / "paths" / f"{task.seed}-{spec_digest(task.spec)}.npz"


def collect_paths(seeds: list[int], work_dir: str | Path, preset: str = "paper",
                  max_iterations: int = MAX_ITERATIONS, progress: bool = True,
                  **execution: Any) -> list[dict[str, Any]]:
    """Run the training searches of ``seeds`` on the execution layer (``execution``: the backend
    arguments of :func:`mcdpr_gym.execution.run_tasks`), saving each path as it arrives; the
    journal rows, in the order of ``seeds``."""
    from mcdpr_gym.execution import run_journaled

    work = Path(work_dir)
    tasks = [PathTask(int(s), preset, int(max_iterations)) for s in seeds]

    def arrived(i: int, result: dict[str, Any]) -> dict[str, Any]:
        arrays = result.pop("arrays", None)
        if arrays is not None:
            write_npz_atomic(path_file(work, tasks[i]), arrays)
        return result

    return run_journaled(run_path_task, tasks, [t.spec for t in tasks],
                         lambda i, msg: {"seed": tasks[i].seed, "success": False, "error": msg},
                         journal=work / "paths.jsonl", desc="training searches", unit="search",
                         progress=progress, arrived=arrived, **execution)


def build_dataset(seeds: list[int], work_dir: str | Path, preset: str = "paper",
                  max_iterations: int = MAX_ITERATIONS, command: str = "") -> Path:
    """Join the saved paths of the successful searches of ``seeds`` into ``WORK/dataset.npz``
    (the format of the module docstring); its path."""
    from mcdpr_gym.config import get_preset
    from mcdpr_gym.scenario import scenario_from_seed

    work = Path(work_dir)
    pre = get_preset(preset)
    used, Ms, obstacles, starts, goals, arenas = [], [], [], [], [], []
    for s in seeds:
        f = path_file(work, PathTask(int(s), preset, int(max_iterations)))
        if not f.is_file():
            continue
        with np.load(f) as z:
            Ms.append(z["M"])
        scn = scenario_from_seed(int(s), pre)
        used.append(int(s))
        obstacles.append(np.asarray(scn.obstacles)[:, :3])
        starts.append(np.asarray(scn.bases_start)[:, :2])
        goals.append(np.asarray(scn.bases_goal))
        arenas.append(np.asarray(scn.arena))
    if not used:
        raise ValueError(f"{work}: no saved path of seeds {seeds[0]}..{seeds[-1]}")
    offsets = np.r_[0, np.cumsum([len(m) for m in Ms])].astype(np.int64)
    return write_npz_atomic(work / "dataset.npz", {
        "seeds": np.array(used, dtype=np.int64), "offsets": offsets,
        "M": np.concatenate(Ms).astype(np.float32),
        "obstacles": np.stack(obstacles).astype(np.float32),
        "starts": np.stack(starts).astype(np.float32),
        "goals": np.stack(goals).astype(np.float32), "arenas": np.stack(arenas).astype(np.float32),
        "preset": np.array(preset), "command": np.array(command)})


# -- held-out evaluation ----------------------------------------------------------------------

SAMPLER_KINDS = ("learned", "visibility", "oracle")
ORACLE_SEED_OFFSET = 1_000_003  # the oracle's planner seed is the scenario's plus this [-]


def oracle_pool(seed: int, preset: str, max_iterations: int = MAX_ITERATIONS,
                time_limit: float = TIME_LIMIT, params: dict[str, Any] | None = None
                ) -> np.ndarray:
    """An upper-bound reference pool, not a sampler anyone can run: the base path ``(P, 4, 2)``
    [m] of a successful search of the *same* scenario with another planner seed (``seed +
    ORACLE_SEED_OFFSET``), resampled to steps of at most η/2 per base, so valid by
    construction and exactly on a route that works. Empty when that search fails. What it costs
    is not a proposal's cost, so :func:`held_out_search` counts none of it."""
    from planners.shortcut import resample

    checker = search_checker(seed, preset, params)
    rrt = _adaptive_rrt(checker, None, max_iterations)
    res = rrt.solve(np.random.default_rng(seed + ORACLE_SEED_OFFSET), time_limit)
    if not res.success:
        return np.zeros((0, 4, 2))
    M = res.tree.pos[res.path]
    eta = checker.preset.planner.eta
    return np.concatenate([M[:1]] + [resample(a, b, eta / 2) for a, b in itertools.pairwise(M)])


@dataclass(frozen=True)
class EvalTask:
    """One held-out search: the base search on the scenario of ``seed`` of ``preset`` with a
    proposal pool (``sampler``: the learned model at ``model_path``, or the visibility-graph
    heuristic) mixed in at ``lam`` (``lam = 0``: the plain adaptive search)."""

    seed: int
    preset: str
    sampler: str
    lam: float
    model_path: str = ""  # read by the worker: a path every worker can open
    model_digest: str = ""  # of the model file: a new model reruns
    pool: int = 512  # proposals drawn per search
    max_iterations: int = MAX_ITERATIONS
    time_limit: float = TIME_LIMIT
    params: tuple[tuple[str, Any], ...] = ()  # planner parameter overrides (name, value)
    walk: bool = False  # walk the proposal's routes into the tree first (held_out_search)

    @property
    def spec(self) -> dict[str, Any]:
        """The task's identity in the journal (``params`` and ``walk`` only when set, as in the
        journals written before them)."""
        out = {"seed": self.seed, "preset": self.preset, "sampler": self.sampler,
               "lam": self.lam, "model": self.model_digest if self.sampler == "learned" else "",
               "pool": self.pool, "max_iterations": self.max_iterations,
               "time_limit": self.time_limit}
        if self.params:
            out["params"] = dict(self.params)
        if self.walk:
            out["walk"] = True
        return out


@functools.lru_cache(maxsize=2)
def _model(path: str, digest: str) -> Any:
    """The model a worker reuses for every run with one file (``digest`` in the key, so that a
    model saved again at the same path is loaded again)."""
    from agents.learned_sampler import load_model

    return load_model(path)


def held_out_search(seed: int, preset: str, sampler: str, lam: float, model: Any = None,
                    pool: int = 512, max_iterations: int = MAX_ITERATIONS,
                    time_limit: float = TIME_LIMIT, params: dict[str, Any] | None = None,
                    walk: bool = False) -> dict[str, Any]:
    """One base search on the scenario of ``seed`` with a pool of ``pool`` proposals (the
    ``model``'s for ``sampler = "learned"``, the visibility graph's for ``"visibility"``, a
    solved path's for the upper-bound reference ``"oracle"``, :func:`oracle_pool`) mixed in at
    ``lam``; its row. The CPU time [s] includes making the pool (inference or graph search,
    and the rejection of invalid proposals, whose checks count as collision checks), except the
    oracle's, which is free by definition. ``params``: planner parameter overrides by plan-file
    name (:func:`search_checker`).

    With ``walk``, the proposal's routes are walked into the tree before the search
    (:meth:`planners.rrt.BaseRRT.walk`): the model's :func:`agents.learned_sampler.
    learned_routes` (a route model), the visibility route
    (:func:`planners.visibility.visibility_route`) or the oracle's path; with ``lam > 0`` their
    points are also the pool."""
    from agents.learned_sampler import WALK_ROUTES, learned_pool, learned_routes
    from planners.samplers import MixtureSampler
    from planners.visibility import visibility_pool, visibility_route

    if sampler not in SAMPLER_KINDS:
        raise ValueError(f"sampler {sampler!r}: expected one of {', '.join(SAMPLER_KINDS)}")
    free = oracle_pool(seed, preset, max_iterations, time_limit, params) \
        if sampler == "oracle" and (lam > 0 or walk) else None
    checker = search_checker(seed, preset, params)
    cpu0 = time.process_time()
    kept = 0
    mixture, routes = None, None
    if walk:
        if free is not None:
            routes = [free]  # an empty path walks nowhere
        elif sampler == "learned":
            routes, _ = learned_routes(model, checker, WALK_ROUTES, seed)
        else:
            routes = [visibility_route(checker)]
        kept = sum(len(r) for r in routes)
    if lam > 0:
        if routes is not None:
            proposals = np.concatenate(routes) if routes else np.zeros((0, 4, 2))
        elif free is not None:
            proposals = free
        elif sampler == "learned":
            proposals, _ = learned_pool(model, checker, pool, seed)
        else:
            proposals = visibility_pool(checker, pool, seed)
        kept = len(proposals)
        mixture = MixtureSampler(proposals, lam, name=f"{sampler}(λ={lam:g})")
    pool_s = time.process_time() - cpu0
    res, chk, cpu = base_search(seed, preset, mixture, max_iterations, time_limit, checker,
                                routes)
    return {"seed": seed, "preset": preset, "sampler": sampler, "lam": lam, "walk": walk,
            "success": bool(res.success), "iterations": int(res.iterations),
            "checks": int(chk.collision_checks), "cpu_s": cpu + pool_s, "pool_s": pool_s,
            "pool_kept": kept, "nodes": int(res.tree.n), "error": ""}


def run_eval_task(task: EvalTask) -> dict[str, Any]:
    """A worker's task: :func:`held_out_search` of ``task`` (model loading excluded)."""
    model = _model(task.model_path, task.model_digest) if task.sampler == "learned" \
        and (task.lam > 0 or task.walk) else None
    return held_out_search(task.seed, task.preset, task.sampler, task.lam, model, task.pool,
                           task.max_iterations, task.time_limit, dict(task.params), task.walk)
