"""The planner-vs-policy benchmark: every agent on the same held-out scenarios, in the env.

Agents (``--agents``, comma-separated):

* ``planner`` (or ``planner=NAME``): the planner expert (plans at reset, tracks the plan);
* ``ppo=MODEL.zip``, ``sac=…``, ``bc=…`` (a PPO/SAC zip from ``mcdpr bc``), ``dagger=…`` (a
  PPO zip from ``mcdpr dagger``): SB3 policies, deterministic; ``her=MODEL.zip`` runs on the
  goal-conditioned twin of the env; ``scene=MODEL.zip``: a PPO zip trained on
  :class:`agents.scene.SceneObservation` (the env's observation plus every obstacle), whose
  policy encodes the scene itself at each step (counted in its compute); ``mdn=FILE.pt``: the
  mixture density policy of :mod:`agents.mdn` (the same scene encoding, its mode action);
* ``random``, ``zero``: references (uniform actions; standing still).

Scenarios are the paper scenarios of seeds ``first_seed …`` (default
:data:`HELD_OUT_FIRST_SEED`, 100000: demonstrations, DAgger and training use other seeds and
generator-drawn scenarios). Per episode: outcome, collision, tipping,
the bases' travelled path length [m], time to goal [s] (successes), average γ = γ_k + γ_s over the
steps, and wall-clock compute [s] (planning plus every action's inference, not the simulation;
an SB3 model's inference is the NumPy forward of its weights where it is a plain MLP,
:mod:`agents.inference`, unless ``--inference sb3``).
Per agent (``table.md``, ``summary.csv``): the rates, success with its 95 % Wilson interval
(:func:`wilson_interval`), and the means.

Episodes run on the execution layer (:mod:`mcdpr_gym.execution`), one task per (agent, seed);
``DIR/episodes.jsonl`` records each finished episode, so the same command run again resumes. An
episode that raises is recorded with termination ``error`` and its message; the run goes on.
"""

from __future__ import annotations

import csv
import functools
import io
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mcdpr_gym.execution import run_journaled
from mcdpr_gym.io import file_digest
from mcdpr_gym.scenario import MAX_DIFFICULTY, check_difficulty

GOAL_TWIN = {"mcdpr_gym/MCDPR-v0": "mcdpr_gym/MCDPRGoal-v0",
             "mcdpr_gym/MCDPRKinematic-v0": "mcdpr_gym/MCDPRGoalKinematic-v0"}
SB3_KINDS = ("ppo", "sac", "bc", "dagger", "her", "scene")
INFERENCE = ("lean", "sb3")  # how an SB3 model acts: agents.inference, or SB3's predict
INFERENCE_LABEL = {"lean": "the NumPy forward of its weights (agents.inference)",
                   "sb3": "SB3's predict"}
FILE_KINDS = (*SB3_KINDS, "mdn")  # agents whose argument is a model file
HELD_OUT_FIRST_SEED = 100_000  # the benchmark's first default seed: never trained on
COLUMNS = ("agent", "seed", "termination", "success", "collision", "tipping", "steps",
           "sim_time_s", "path_length_m", "gamma_avg", "compute_s", "error")


@dataclass(frozen=True)
class AgentSpec:
    """One agent of the benchmark: a display ``name``, its ``kind`` and ``arg`` (a planner name
    or a model path); ``inference`` (SB3 models): ``"lean"``, the weights' NumPy forward where
    the policy is a plain MLP (:mod:`agents.inference`), or ``"sb3"``, SB3's ``predict``."""

    name: str
    kind: str
    arg: str | None = None
    digest: str | None = None  # of the model file (journal identity: a retrained model reruns)
    inference: str = "lean"


def parse_agents(text: str, inference: str = "lean") -> list[AgentSpec]:
    """``"planner,ppo=run/model.zip,random"`` → specs; ``ValueError`` naming a bad entry.
    ``inference``: how the SB3 models act (:class:`AgentSpec`)."""
    if inference not in INFERENCE:
        raise ValueError(f"--inference {inference!r}: expected one of {', '.join(INFERENCE)}")
    out = []
    for item in (t.strip() for t in text.split(",")):
        kind, _, arg = item.partition("=")
        if kind == "planner":
            out.append(AgentSpec(item, "planner", arg or "adaptive-rrt"))
        elif kind in ("random", "zero") and not arg:
            out.append(AgentSpec(kind, kind))
        elif kind in FILE_KINDS and arg:
            if not Path(arg).is_file():
                raise ValueError(f"--agents {item!r}: no model file {arg}")
            out.append(AgentSpec(kind, kind, arg, file_digest(arg), inference))
        else:
            raise ValueError(f"--agents {item!r}: expected planner[=NAME], random, zero, or "
                             f"{'|'.join(FILE_KINDS)}=MODEL.zip")
    if len({a.name for a in out}) != len(out):
        raise ValueError(f"--agents {text!r}: an agent appears more than once")
    return out


def _load_sb3(path: str, env: Any = None) -> Any | None:
    """The PPO or SAC model in ``path`` (a bc or dagger zip is one of them), or None."""
    from stable_baselines3 import PPO, SAC

    from agents.bc import SB3_LOAD_ERRORS

    for cls in (PPO, SAC):
        try:
            return cls.load(path, env=env, device="cpu")
        except SB3_LOAD_ERRORS:
            continue
    return None


def _sb3_policy(spec: AgentSpec, env: Any) -> Callable[[Any], np.ndarray]:
    if spec.kind == "scene":
        return _scene_policy(spec, env)
    if spec.kind == "mdn":
        from agents.mdn import load_mdn, mdn_policy

        if spec.arg is None:
            raise ValueError(f"--agents {spec.name}: expected a model file (name=PATH)")
        return mdn_policy(load_mdn(spec.arg), env)
    if spec.arg is None:
        raise ValueError(f"--agents {spec.name}: expected a model file (name=PATH)")
    model = _load_sb3(spec.arg, env)
    if model is None:
        raise ValueError(f"--agents {spec.name}={spec.arg}: not a PPO or SAC model file")
    return _actor(model, spec)


def _actor(model: Any, spec: AgentSpec) -> Callable[[Any], np.ndarray]:
    """The deterministic action of a loaded SB3 ``model``: :func:`agents.inference.lean_policy`
    when ``spec.inference`` is ``"lean"`` and the policy is a plain MLP, else ``predict``."""
    from agents.inference import lean_policy

    lean = lean_policy(model) if spec.inference == "lean" else None
    if lean is not None:
        return lean
    return lambda obs: model.predict(obs, deterministic=True)[0]


def inference_used(spec: AgentSpec) -> str:
    """How ``spec``'s policy acts (as :func:`_actor` decides): ``"lean"``, ``"sb3"`` (SB3's
    ``predict``), or ``""`` for agents without an SB3 model."""
    from agents.inference import LeanPolicy

    if spec.kind not in SB3_KINDS:
        return ""
    if spec.kind == "her" or spec.arg is None:  # her: a dict observation, loaded with its env
        return "sb3"
    model = _load_sb3(spec.arg)
    return "lean" if model is not None and isinstance(_actor(model, spec), LeanPolicy) else "sb3"


def _scene_policy(spec: AgentSpec, env: Any) -> Callable[[Any], np.ndarray]:
    """The deterministic action of a PPO zip on :class:`agents.scene.SceneObservation` (with
    the route block when the model's input is that long): the blocks of the env's observation
    and current scenario, then the model's action."""
    from stable_baselines3 import PPO

    from agents.scene import SceneObservation, route_block, scenario_guide, scene_block

    if spec.arg is None:
        raise ValueError(f"--agents {spec.name}: expected a model file (name=PATH)")
    try:
        n = int(np.prod(PPO.load(spec.arg, device="cpu").observation_space.shape or (0,)))
        wrapped = SceneObservation(env, route=n != int(np.prod(
            SceneObservation(env).observation_space.shape or (0,))))
        model = PPO.load(spec.arg, env=wrapped, device="cpu")
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise ValueError(f"--agents {spec.name}={spec.arg}: not a PPO model of the scene "
                         f"observation ({exc})") from None
    act = _actor(model, spec)
    cache: dict[str, Any] = {}

    def policy(obs: Any) -> np.ndarray:
        scn = env.unwrapped.scenario
        parts = [np.asarray(obs, np.float32),
                 scene_block(obs, scn.obstacles, scn.target_obstacle, wrapped.slots)]
        if wrapped.route:
            if cache.get("scenario") is not scn:
                cache.update(scenario=scn, guide=scenario_guide(scn))
            parts.append(route_block(obs, cache["guide"]))
        return act(np.concatenate(parts))
    return policy


def _make(spec: AgentSpec, env_id: str, max_steps: int | None = None,
          difficulty: int = MAX_DIFFICULTY
          ) -> tuple[Any, Callable[[int], Callable[[Any], np.ndarray]] | None]:
    """The env of an agent (its scenarios at ``difficulty``) and its policy maker:
    ``policy_for(seed)`` gives the episode of ``seed`` its policy (the ``random`` agent draws
    from a generator seeded by the scenario seed, so an episode does not depend on which
    episodes ran before it). None: the env's expert acts."""
    import gymnasium as gym

    import mcdpr_gym  # noqa: F401

    kwargs: dict[str, Any] = {"max_episode_steps": max_steps, "difficulty": difficulty}
    if spec.kind == "planner":
        return gym.make(env_id, expert=spec.arg, **kwargs), None
    if spec.kind == "her":
        if env_id not in GOAL_TWIN:
            raise ValueError(f"--env {env_id}: no goal-conditioned twin for her")
        env = gym.make(GOAL_TWIN[env_id], **kwargs)
    else:
        env = gym.make(env_id, **kwargs)
    if spec.kind == "random":
        def random_policy(seed: int) -> Callable[[Any], np.ndarray]:
            rng = np.random.default_rng(seed)
            return lambda obs: rng.uniform(-1, 1, 11).astype(np.float32)
        return env, random_policy
    if spec.kind == "zero":
        return env, lambda seed: lambda obs: np.zeros(11, dtype=np.float32)
    policy = _sb3_policy(spec, env)
    return env, lambda seed: policy


def check_agents(agents: Sequence[AgentSpec], env_id: str, max_steps: int | None = None,
                 difficulty: int = MAX_DIFFICULTY) -> None:
    """Make every agent's env and load every policy agent's model once, before any episode:
    ``ValueError`` naming the flag or the agent when ``env_id`` is not a registered env,
    ``max_steps`` is not a positive integer, an expert is unknown, or a file is not a model it
    can run (a benchmark would otherwise record every episode of it as an error and exit 0)."""
    from mcdpr_gym.envs import check_env_id

    if max_steps is not None and (isinstance(max_steps, bool) or not isinstance(max_steps, int)
                                  or max_steps < 1):
        raise ValueError(f"--max-episode-steps = {max_steps!r}: expected an integer >= 1")
    check_env_id(env_id)
    for spec in agents:
        try:
            env, _ = _make(spec, env_id, max_steps, difficulty)
        except ValueError as exc:
            msg = str(exc)
            raise ValueError(msg if msg.startswith("--") else f"--agents {spec.name}: {msg}"
                             ) from None
        env.close()


def run_episode(env: Any, policy: Callable[[Any], np.ndarray] | None, seed: int
                ) -> dict[str, Any]:
    """One episode on the scenario of ``seed``; the row of :data:`COLUMNS` (without agent)."""
    from mcdpr_gym.envs.core import COLLISIONS

    t0 = time.perf_counter()
    obs, _ = env.reset(seed=seed, options={"scenario_seed": seed})
    compute = time.perf_counter() - t0 if policy is None else 0.0  # the expert plans in reset
    u = env.unwrapped
    prev = u.state["bases"][:, :2]
    path, gammas, steps = 0.0, [], 0
    while True:
        t0 = time.perf_counter()
        a = u.expert_action() if policy is None else policy(obs)
        compute += time.perf_counter() - t0
        obs, _, term, trunc, info = env.step(a)
        steps += 1
        bases = u.state["bases"][:, :2]
        path += float(np.linalg.norm(bases - prev, axis=-1).sum())
        prev = bases
        gammas.append(info["gamma_k"] + info["gamma_s"])
        if term or trunc:
            break
    end = info["termination"] or "time limit"
    return {"seed": seed, "termination": end, "success": end == "success",
            "collision": end in COLLISIONS, "tipping": end == "tipping", "steps": steps,
            "sim_time_s": u.state["time"], "path_length_m": path,
            "gamma_avg": float(np.mean(gammas)), "compute_s": compute, "error": ""}


@dataclass(frozen=True)
class EpisodeTask:
    """One benchmark episode: an agent on the scenario of one seed (picklable)."""

    agent: AgentSpec
    seed: int
    env_id: str
    max_steps: int | None = None
    difficulty: int = MAX_DIFFICULTY

    @property
    def spec(self) -> dict[str, Any]:
        """The task's identity in the journal (the paper level's without a difficulty key, as
        journals written before there were levels)."""
        out = {"agent": self.agent.name, "kind": self.agent.kind, "arg": self.agent.arg,
               "digest": self.agent.digest, "seed": self.seed, "env_id": self.env_id,
               "max_steps": self.max_steps}
        if self.agent.kind in SB3_KINDS and self.agent.inference != "sb3":
            out["inference"] = self.agent.inference  # journals before it: SB3's predict
        if self.difficulty != MAX_DIFFICULTY:
            out["difficulty"] = self.difficulty
        return out


@functools.lru_cache(maxsize=4)
def _agent(agent: AgentSpec, env_id: str, max_steps: int | None, difficulty: int
           ) -> tuple[Any, Any]:
    """The env and policy maker a worker reuses for every episode of one agent."""
    return _make(agent, env_id, max_steps, difficulty)


def run_task(task: EpisodeTask) -> dict[str, Any]:
    """A worker's task: one episode, its row of :data:`COLUMNS`."""
    env, policy_for = _agent(task.agent, task.env_id, task.max_steps, task.difficulty)
    policy = None if policy_for is None else policy_for(task.seed)
    return {"agent": task.agent.name, **run_episode(env, policy, task.seed)}


def error_row(task: EpisodeTask, message: str) -> dict[str, Any]:
    """The row of an episode that raised: termination ``error``, the message in ``error``."""
    return {"agent": task.agent.name, "seed": task.seed, "termination": "error",
            "success": False, "collision": False, "tipping": False, "steps": 0,
            "sim_time_s": math.nan, "path_length_m": math.nan, "gamma_avg": math.nan,
            "compute_s": math.nan, "error": message}


def run_benchmark(agents: Sequence[AgentSpec], seeds: Sequence[int], env_id: str,
                  progress: bool = True, max_steps: int | None = None,
                  journal: str | Path | None = None, jobs: int | None = 1,
                  difficulty: int = MAX_DIFFICULTY, **execution: Any) -> list[dict[str, Any]]:
    """Rows for every agent on every seed, agent-major (``max_steps`` overrides the env's time
    limit). Episodes run on the execution layer (``jobs`` and ``execution``: the arguments of
    :func:`mcdpr_gym.execution.run_tasks`); with a ``journal`` file, episodes already recorded
    there are not run again. ``difficulty``: the scenarios' level (0 … 3, the paper task by
    default; :data:`mcdpr_gym.scenario.DIFFICULTIES`)."""
    difficulty = check_difficulty(difficulty, "--difficulty")
    tasks = [EpisodeTask(a, int(s), env_id, max_steps, difficulty) for a in agents
             for s in seeds]
    rows = run_journaled(run_task, tasks, [t.spec for t in tasks],
                         lambda i, msg: error_row(tasks[i], msg), journal=journal,
                         desc="benchmark", unit="episode", progress=progress, jobs=jobs,
                         **execution)
    return [{k: (math.nan if v is None else v) for k, v in r.items()} for r in rows]


def _mean(values: Sequence[float]) -> float:
    vals = [v for v in values if math.isfinite(v)]
    return float(np.mean(vals)) if vals else math.nan


Z_95 = 1.959963984540054  # the standard normal's 97.5 % quantile


def wilson_interval(k: int, n: int, z: float = Z_95) -> tuple[float, float]:
    """The Wilson score interval of a binomial proportion, ``k`` successes of ``n`` (95 % by
    default), as fractions in [0, 1]:

        (p + z²/2n ± z·√(p(1 − p)/n + z²/4n²)) / (1 + z²/n),  p = k / n

    ``(nan, nan)`` for ``n = 0``; ``ValueError`` unless ``0 ≤ k ≤ n``."""
    if n < 0 or k < 0 or k > n:
        raise ValueError(f"wilson_interval: expected 0 <= k <= n, got k = {k}, n = {n}")
    if n == 0:
        return math.nan, math.nan
    p, z2 = k / n, z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z / (1 + z2 / n) * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n))
    return max(0.0, centre - half), min(1.0, centre + half)


def summary(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per agent: episodes, success / collision / tipping rates [%] (success with its 95 %
    Wilson interval), mean path length [m] and time to goal [s] over successes, mean γ, mean
    compute per episode [s]."""
    out = []
    for name in dict.fromkeys(r["agent"] for r in rows):
        mine = [r for r in rows if r["agent"] == name]
        ok = [r for r in mine if r["success"]]
        n = len(mine)
        lo, hi = wilson_interval(len(ok), n)
        out.append({"agent": name, "episodes": n,
                    "success_pct": 100.0 * len(ok) / n,
                    "success_lo_pct": 100.0 * lo, "success_hi_pct": 100.0 * hi,
                    "collision_pct": 100.0 * sum(r["collision"] for r in mine) / n,
                    "tipping_pct": 100.0 * sum(r["tipping"] for r in mine) / n,
                    "path_length_m": _mean([r["path_length_m"] for r in ok]),
                    "time_to_goal_s": _mean([r["sim_time_s"] for r in ok]),
                    "gamma_avg": _mean([r["gamma_avg"] for r in mine]),
                    "compute_s": _mean([r["compute_s"] for r in mine])})
    return out


def _fmt(v: float, spec: str) -> str:
    return format(v, spec) if math.isfinite(v) else "n/a"


def table_markdown(summ: Sequence[dict[str, Any]], footer: str = "") -> str:
    lines = ["| Agent | Episodes | Success [%] (95 % CI) | Collisions [%] | Tipping [%] "
             "| Path length [m] | Time to goal [s] | Average γ | Compute per episode [s] |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for s in summ:
        lines.append(f"| {s['agent']} | {s['episodes']} | {s['success_pct']:.0f} "
                     f"[{s['success_lo_pct']:.0f}, {s['success_hi_pct']:.0f}] "
                     f"| {s['collision_pct']:.0f} | {s['tipping_pct']:.0f} "
                     f"| {_fmt(s['path_length_m'], '.2f')} | {_fmt(s['time_to_goal_s'], '.1f')} "
                     f"| {_fmt(s['gamma_avg'], '.3f')} | {_fmt(s['compute_s'], '.3f')} |")
    lines.append("")
    lines.append("Success with its 95 % Wilson score interval; path length and time to goal "
                 "over successful episodes; γ and compute over all.")
    if footer:
        lines += ["", footer]
    return "\n".join(lines) + "\n"


def summary_csv(summ: Sequence[dict[str, Any]]) -> str:
    """:func:`summary`'s rows as CSV (one per agent, success's interval bounds included)."""
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(summ[0]) if summ else ["agent"],
                       lineterminator="\n")
    w.writeheader()
    w.writerows(summ)
    return buf.getvalue()


def rows_csv(rows: Sequence[dict[str, Any]]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    return buf.getvalue()


def plot(rows: Sequence[dict[str, Any]], summ: Sequence[dict[str, Any]], out: Path
         ) -> list[Path]:
    """``success_vs_compute.png`` and ``per_scenario.png`` (outcome per agent and seed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mcdpr_gym.io import atomic_target

    paths = []
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for s in summ:
        ax.scatter(max(s["compute_s"], 1e-4), s["success_pct"], s=40)
        ax.annotate(s["agent"], (max(s["compute_s"], 1e-4), s["success_pct"]),
                    textcoords="offset points", xytext=(4, 4), fontsize=8)
    ax.set_xscale("log")
    ax.set(xlabel="compute per episode [s]", ylabel="success [%]", ylim=(-5, 105),
           title="success vs compute")
    fig.tight_layout()
    paths.append(_save(fig, out / "success_vs_compute.png", atomic_target))
    agents = list(dict.fromkeys(r["agent"] for r in rows))
    seeds = list(dict.fromkeys(r["seed"] for r in rows))
    codes = {"success": 0, "tipping": 2, "time limit": 3, "error": 3}
    grid = np.full((len(agents), len(seeds)), 1.0)  # 1: collision / cable constraint
    for r in rows:
        grid[agents.index(r["agent"]), seeds.index(r["seed"])] = codes.get(r["termination"], 1)
    fig, ax = plt.subplots(figsize=(max(4, 0.3 * len(seeds) + 2), 0.5 * len(agents) + 1.5))
    cmap = matplotlib.colors.ListedColormap(["#3a9a50", "#d95f3b", "#8e44ad", "#bbbbbb"])
    ax.imshow(grid, cmap=cmap, vmin=-0.5, vmax=3.5, aspect="auto")
    ax.set_yticks(range(len(agents)), agents)
    ax.set_xticks(range(len(seeds)), [str(s) for s in seeds], rotation=90, fontsize=6)
    ax.set(xlabel="scenario seed", title="outcome: green success, red collision/cable, "
           "purple tipping, grey time limit (or error)")
    ax.title.set_fontsize(8)
    fig.tight_layout()
    paths.append(_save(fig, out / "per_scenario.png", atomic_target))
    return paths


def _save(fig: Any, path: Path, atomic_target: Any) -> Path:
    import matplotlib.pyplot as plt

    with atomic_target(path) as tmp:
        fig.savefig(tmp, format="png", dpi=120)
    plt.close(fig)
    return path
