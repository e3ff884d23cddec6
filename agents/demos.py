"""Expert demonstrations: the planner expert rolled out in an environment, stored as a Minari
dataset.

Each episode resets the env on the paper scenario of one seed (``options={"scenario_seed": s}``,
also the reset seed, so the dataset's episode seeds are the scenario seeds; at a graded level,
``difficulty``, the level's scenario of that seed), plans with the
expert and follows ``env.unwrapped.expert_action()`` to the end. Per step the infos carry
``expert_success`` (did the planner find a plan), ``plan_time_s``, ``plan_nodes`` and
``scenario_seed`` (constant over the episode): failed expert episodes are kept and flagged, not
dropped. Datasets live under ``$MINARI_DATASETS_PATH`` (Minari's default otherwise) and are created
and loaded offline.

Episodes run on the execution layer (:mod:`mcdpr_gym.execution`: local processes or Ray), one
task per scenario seed. Each finished episode comes back to this process, is saved at once as
``WORK/episodes/SEED-DIGEST.npz`` and recorded in ``WORK/demos.jsonl`` (workers write no
files); the same command run again skips the recorded seeds, and the
dataset is written from the episode files, in seed order, once every seed is done. ``WORK``
defaults to ``runs/demos/<dataset id with / as __>``. A scenario whose episode raised is
reported (and recorded) with its error; the dataset is written without it.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import shutil
import warnings
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from mcdpr_gym.execution import run_journaled, spec_digest
from mcdpr_gym.io import write_npz_atomic
from mcdpr_gym.scenario import MAX_DIFFICULTY, check_difficulty

DEFAULT_ENV = "mcdpr_gym/MCDPRKinematic-v0"


@dataclass(frozen=True)
class DemoStats:
    """What a demonstration run produced."""

    dataset_id: str
    episodes: int  # episodes in the dataset
    expert_successes: int  # episodes whose planner found a plan
    goal_reached: int  # episodes that ended in success
    steps: int
    errors: dict[int, str] = field(default_factory=dict)  # scenario seed → error of its episode
    work_dir: str = ""  # the episode files and the journal


@dataclass(frozen=True)
class DemoTask:
    """One expert episode: the scenario seed, the env and the expert (all picklable)."""

    seed: int
    env_id: str
    planner: str
    options_json: str  # the expert's options as sorted JSON (hashable, for the env cache)
    difficulty: int = MAX_DIFFICULTY  # the scenario's graded level (3: the paper task)

    @property
    def spec(self) -> dict[str, Any]:
        """The task's identity in the journal (the paper level's without a difficulty key, as
        journals written before there were levels)."""
        out = {"seed": self.seed, "env_id": self.env_id, "planner": self.planner,
               "expert_options": json.loads(self.options_json)}
        if self.difficulty != MAX_DIFFICULTY:
            out["difficulty"] = self.difficulty
        return out


@functools.lru_cache(maxsize=4)
def _expert_env(env_id: str, planner: str, options_json: str,
                difficulty: int = MAX_DIFFICULTY) -> Any:
    """The env a worker reuses for every episode of one (env, expert, level)."""
    import gymnasium as gym

    import mcdpr_gym  # noqa: F401  (registers the envs)

    return gym.make(env_id, expert=planner, expert_options=json.loads(options_json),
                    difficulty=difficulty)


def _episode(env: Any, seed: int) -> dict[str, Any]:
    """One expert episode on the scenario of ``seed``: the arrays of a Minari episode
    (``observations``, ``actions``, ``rewards``, ``terminations``, ``truncations`` and
    ``info.<key>``) and whether the expert planned / reached the goal."""
    obs, _ = env.reset(seed=seed, options={"scenario_seed": seed})
    plan = env.unwrapped.expert.plan
    meta = {"expert_success": bool(plan.success),
            "plan_time_s": float(plan.timing.get("planning_time_s", np.nan)),
            "plan_nodes": int(plan.stats.get("nodes") or 0), "scenario_seed": int(seed)}
    observations, actions, rewards, terms, truncs = [obs], [], [], [], []
    reached = False
    while True:
        a = env.unwrapped.expert_action()
        obs, r, term, trunc, info = env.step(a)
        observations.append(obs)
        actions.append(a)
        rewards.append(float(r))
        terms.append(bool(term))
        truncs.append(bool(trunc))
        if term or trunc or not plan.success:
            reached = info["termination"] == "success"
            if not (term or trunc):  # no plan: stop after one standing-still step, truncated
                truncs[-1] = True
            break
    n = len(observations)
    arrays = {"observations": np.stack(observations), "actions": np.stack(actions),
              "rewards": np.asarray(rewards), "terminations": np.asarray(terms),
              "truncations": np.asarray(truncs)}
    arrays.update({f"info.{k}": np.full(n, v) for k, v in meta.items()})
    return {"arrays": arrays, "expert_success": bool(plan.success), "reached": bool(reached)}


def episode_path(work_dir: str | Path, task: DemoTask) -> Path:
    """Where the episode of ``task`` is saved: ``episodes/SEED-DIGEST.npz`` (the digest of the
    task's spec, so that other envs or experts in the same folder never share a file)."""
    return Path(work_dir) / "episodes" / f"{task.seed}-{spec_digest(task.spec)}.npz"


def run_demo(task: DemoTask) -> dict[str, Any]:
    """A worker's task: roll the expert on one scenario; the episode's arrays and its row."""
    env = _expert_env(task.env_id, task.planner, task.options_json, task.difficulty)
    ep = _episode(env, task.seed)
    return {"seed": task.seed, "expert_success": ep["expert_success"], "reached": ep["reached"],
            "steps": len(ep["arrays"]["actions"]), "error": "", "arrays": ep["arrays"]}


def save_episode(work_dir: str | Path, task: DemoTask, result: dict[str, Any]
                 ) -> dict[str, Any]:
    """Write the arrays of a :func:`run_demo` result to its episode file (atomically, in the
    driver's work folder, wherever the worker ran); the row without them."""
    row = {k: v for k, v in result.items() if k != "arrays"}
    write_npz_atomic(episode_path(work_dir, task), result["arrays"])
    return row


def load_episode(path: str | Path, seed: int) -> Any:
    """The Minari ``EpisodeBuffer`` of a saved episode file."""
    from minari.data_collector import EpisodeBuffer

    with np.load(path) as z:
        infos = {k[len("info."):]: z[k] for k in z.files if k.startswith("info.")}
        return EpisodeBuffer(id=None, seed=int(seed), observations=z["observations"],
                             actions=z["actions"], rewards=z["rewards"].tolist(),
                             terminations=z["terminations"].tolist(),
                             truncations=z["truncations"].tolist(), infos=infos)


def check_new_dataset(dataset_id: str, flag: str) -> Path:
    """The folder of a new Minari dataset ``dataset_id``, checked before any episode: an id of
    the form ``namespace/name-vN`` (Minari's own pattern, with the version and a namespace) that
    no dataset, whole or broken, has yet; ``ValueError`` naming ``flag`` otherwise."""
    from minari.dataset.minari_dataset import DATASET_ID_RE
    from minari.storage import get_dataset_path

    match = DATASET_ID_RE.fullmatch(dataset_id) if isinstance(dataset_id, str) else None
    if match is None or match.group("version") is None or not match.group("namespace"):
        raise ValueError(f"{flag} {dataset_id!r}: expected a Minari dataset id "
                         "namespace/name-vN, e.g. mcdpr/paper/expert-v0")
    path = get_dataset_path(dataset_id)
    if os.path.lexists(path):
        raise ValueError(f"{flag} {dataset_id!r}: already exists ({path}); delete it first "
                         f"(minari.delete_dataset({dataset_id!r}), or the folder if it is "
                         "broken)")
    return path


@contextlib.contextmanager
def _removed_on_error(folder: Path) -> Iterator[None]:
    """Remove ``folder`` (a dataset being written) when the block raises, if the block made
    it: a failed write leaves no half dataset, which would make every later
    ``minari.list_local_datasets()`` fail. A folder already there (another run's dataset that
    appeared while this one collected its episodes) is left alone."""
    existed = os.path.lexists(folder)
    try:
        yield
    except BaseException:
        if not existed:
            shutil.rmtree(folder, ignore_errors=True)
        raise


def default_work_dir(dataset_id: str) -> Path:
    """``runs/demos/<dataset id with / as __>``."""
    return Path("runs") / "demos" / dataset_id.replace("/", "__")


def collect_demos(dataset_id: str, seeds: Iterable[int], env_id: str = DEFAULT_ENV,
                  planner: str = "adaptive-rrt", expert_options: dict[str, Any] | None = None,
                  progress: bool = True, work_dir: str | Path | None = None,
                  jobs: int | None = 1, difficulty: int = MAX_DIFFICULTY,
                  **execution: Any) -> DemoStats:
    """Roll the ``planner`` expert on the scenarios of ``seeds`` in ``env_id`` and write the
    Minari dataset ``dataset_id`` (e.g. ``mcdpr/paper/expert-v0``; an existing id is refused).
    ``difficulty``: the scenarios' graded level (0 … 3, :data:`mcdpr_gym.scenario.DIFFICULTIES`;
    the paper task by default).
    Resumable through ``work_dir``; ``jobs`` and ``execution`` (``backend``, ``ray_address``,
    ``chunk_size``) are those of :func:`mcdpr_gym.execution.run_tasks`."""
    import minari

    difficulty = check_difficulty(difficulty, "difficulty")
    target = check_new_dataset(dataset_id, "dataset")
    seeds = [int(s) for s in seeds]
    if not seeds:
        raise ValueError("seeds: expected at least one scenario seed")
    work = Path(work_dir) if work_dir is not None else default_work_dir(dataset_id)
    options = json.dumps(expert_options or {}, sort_keys=True)
    tasks = [DemoTask(s, env_id, planner, options, difficulty) for s in seeds]
    rows = run_journaled(
        run_demo, tasks, [t.spec for t in tasks],
        lambda i, msg: {"seed": seeds[i], "expert_success": False, "reached": False,
                        "steps": 0, "error": msg},
        journal=work / "demos.jsonl", desc="demos", unit="episode", progress=progress,
        jobs=jobs, arrived=lambda i, result: save_episode(work, tasks[i], result), **execution)
    ok = [(t, r) for t, r in zip(tasks, rows, strict=True) if not r["error"]]
    if not ok:
        raise ValueError(f"demos: every episode raised, no dataset written; first error: "
                         f"{rows[0]['error']}")
    level = "paper" if difficulty == MAX_DIFFICULTY else f"difficulty-{difficulty}"
    buffers = [load_episode(episode_path(work, t), t.seed) for t, _ in ok]
    with warnings.catch_warnings(), _removed_on_error(target):
        warnings.filterwarnings("ignore", message=".*author_email.*")
        minari.create_dataset_from_buffers(
            dataset_id=dataset_id, buffer=buffers, env=env_id, eval_env=env_id,
            algorithm_name=f"{planner}-expert", author="mcdpr-gym (agents.demos)",
            code_permalink="agents/demos.py",
            description=f"The {planner} planner expert in {env_id} on {level} scenarios "
                        f"{seeds[0]}..{seeds[-1]} ({len(ok)} episodes); infos flag episodes "
                        "without a plan (expert_success = False).",
            data_format="hdf5")
    return DemoStats(dataset_id, len(ok), sum(r["expert_success"] for _, r in ok),
                     sum(r["reached"] for _, r in ok), sum(r["steps"] for _, r in ok),
                     {r["seed"]: r["error"] for r in rows if r["error"]}, str(work))
