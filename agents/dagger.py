"""DAgger (Ross, Gordon, Bagnell 2011) with the planner as the expert, on our behaviour cloning.

Each round rolls the current learner in the env with the β-mixture: at every step the expert's
action is executed with probability β_i = ``beta0 · beta_decay^i`` (round 0 with ``beta0 = 1``:
the expert's own rollouts), the learner's deterministic action otherwise. **Every visited state
is labelled with the expert's action at that state**, the rows are appended to the dataset
(aggregation), and the policy is trained further on the whole dataset by
:func:`agents.bc.train_bc` (MSE on the deterministic action of an SB3 PPO ``MlpPolicy``; the
saved zip is the same SB3 model as ``mcdpr bc``'s, so ``mcdpr benchmark --agents dagger=ZIP``
and ``mcdpr train --init ZIP`` take it).

**The expert at an arbitrary state** (:class:`PlanLabeller`). The planner expert of the envs
(:class:`planners.expert.PlannerExpert`) is a plan from the start plus a tracker
(:class:`planners.expert.PlanTracker`: feed-forward of the plan's velocity plus a
proportional pull onto the reference at the plan's clock τ). A learner's state is generally off
that reference, so the labeller

1. labels with the tracker's action at τ while the tracking error there (the worst base
   column or the end-effector, [m]) is at most ``resync``;
2. otherwise re-times: τ moves to the plan sample nearest the state (the latest of the near
   ties, so a learner that waits at a pause of the plan is told to go on) and the tracker acts
   from there, while that nearest distance is at most ``drift``;
3. otherwise re-plans from the learner's state (a scenario whose start is the current poses and
   end-effector position; the same planner, margins and a fixed work budget of
   ``plan_iterations`` RRT iterations, so the plans do not depend on the machine's load unless
   a search runs into ``time_limit``) and
   tracks the new plan from τ = 0. A re-plan that fails (no plan, or a start the planner
   rejects, e.g. inside its robust margins) keeps the old plan, re-timed, and is not retried
   for :data:`RETRY_AFTER` steps; after :data:`MAX_FAILED_PLANS` failures in an episode the
   expert only re-times (a failing search can take its whole ``time_limit``).

Options for a teacher a policy can imitate (all off by default; docs/learning.md, "DAgger at
level 2: why it fails"): ``lookahead`` tracks the plan that far ahead of τ (with a small
``resync`` the label is then a path pursuit, a function of the state given the plan, and says
"go" at the start, where the plan is at rest); ``candidates`` keeps the shortest of that many
plans per search (fewer route modes); ``clearance`` / ``cable_slack`` plan with wider margins
than the planner's own, leaving room for a learner's errors; the config's ``noise`` perturbs
the expert's executed actions (DART, Laskey et al. 2017) while its labels stay clean; the
config's ``scene_obs`` gives the learner every obstacle (:class:`agents.scene.SceneObservation`).

Its compute is counted (:class:`LabelStats`: plans, failed plans, planning time, re-timings,
labels and the wall-clock time of all labelling).

With ``keep_best`` (the default, as in Ross et al.'s choice of the best policy on validation)
the model returned is that of the round whose learner did best alone on the evaluation
scenarios (the later round on ties), not necessarily the last.

Scenario seeds: round ``i``'s episodes are the level's scenarios of seeds ``first_seed + i·E …``
(``E`` episodes per round), the per-round evaluation of the learner alone uses seeds from
``first_seed + EVAL_OFFSET``; all must lie below :data:`agents.benchmark.HELD_OUT_FIRST_SEED`,
the benchmark's first default seed (its scenarios are never trained on).

``imitation`` (1.0.1, its DAgger trainer) is not used: it requires ``gymnasium~=0.29`` and
``stable-baselines3~=2.2.1``, and this project runs gymnasium 1.x and SB3 2.9.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from agents.bc import MAX_SB3_SEED
from agents.benchmark import HELD_OUT_FIRST_SEED
from mcdpr_gym.scenario import check_difficulty

DEFAULT_ENV = "mcdpr_gym/MCDPRKinematic-v0"
RETRY_AFTER = 25  # steps before a failed re-plan is tried again
MAX_FAILED_PLANS = 3  # failed plans in an episode after which it only re-times
EVAL_OFFSET = 50_000  # the evaluation scenarios' seeds start this far after first_seed
TIE_TOLERANCE = 0.01  # plan samples this close to the nearest one count as ties [m]
DATASET_KEYS = ("obs", "actions", "round", "seed", "step", "learner")


# -- the expert at any state ----------------------------------------------------------------
@dataclass
class LabelStats:
    """The labeller's compute (cumulative)."""

    labels: int = 0  # actions labelled
    plans: int = 0  # plans made (the one at reset included)
    failed_plans: int = 0  # plans without success (or with a start the planner rejects)
    plan_time_s: float = 0.0  # wall-clock time in the planner [s]
    label_time_s: float = 0.0  # wall-clock time of all labelling, planning included [s]
    retimes: int = 0  # re-timings onto the nearest plan sample

    def minus(self, other: LabelStats) -> LabelStats:
        """The compute since ``other`` (an earlier copy)."""
        return LabelStats(**{f.name: getattr(self, f.name) - getattr(other, f.name)
                             for f in dataclasses.fields(self)})


def tracking_distance(bases: np.ndarray, ee: np.ndarray, ref_bases: np.ndarray,
                      ref_ee: np.ndarray) -> np.ndarray:
    """Distance [m] of a state (``bases (4, ≥2)``, ``ee (3,)``) to reference samples
    (``ref_bases (K, 4, ≥2)``, ``ref_ee (K, 3)``): per sample the larger of the worst base
    column's and the end-effector's distance, ``(K,)``."""
    base = np.linalg.norm(ref_bases[..., :2] - bases[None, :, :2], axis=-1).max(axis=-1)
    return np.maximum(base, np.linalg.norm(ref_ee - ee[None], axis=-1))


def nearest_sample(dist: np.ndarray, tolerance: float = TIE_TOLERANCE) -> int:
    """Index of the nearest sample, the latest of those within ``tolerance`` [m] of the
    nearest distance (a plan that pauses has many equally near samples)."""
    return int(np.flatnonzero(dist <= dist.min() + tolerance)[-1])


def base_path_length(plan: Any) -> float:
    """Summed length [m] of the four bases' paths (x, y) in ``plan``'s trajectory."""
    xy = np.asarray(plan.trajectory["bases"], dtype=float)[..., :2]
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=-1).sum())


def start_at(scenario: Any, state: dict[str, Any]) -> Any:
    """``scenario`` with its start replaced by ``state``'s base poses (headings wrapped to
    (−π, π]) and end-effector position."""
    bases = np.array(state["bases"], dtype=float)
    bases[:, 2] = np.angle(np.exp(1j * bases[:, 2]))
    return dataclasses.replace(scenario, bases_start=bases,
                               ee_start=np.array(state["ee"], dtype=float))


class PlanLabeller:
    """The planner expert's action at any state (the module docstring has the rule).

    ``drift`` [m]: the largest distance to the plan that re-timing covers (beyond it: re-plan);
    ``resync`` [m]: the tracking error at the plan's clock beyond which it re-times;
    ``plan_iterations``: the planner's work budget per plan (``time_limit`` [s] is only a
    safety net); ``wrench_slack`` [N]: as :class:`planners.expert.PlannerExpert`'s.
    ``clearance`` [m] (bases beyond eq. 2 and 3), ``cable_slack`` [m] (eq. 5 and 6 at the
    waypoints) and ``tip_margin`` [N·m] (eq. 7): a more cautious teacher than the planner's
    own margins (``None``: the preset's ``PlannerConfig`` and :data:`ROBUST_SLACK`), whose
    plans leave a learner room for its errors (docs/learning.md, "DAgger at level 2").
    """

    def __init__(self, planner: str = "adaptive-rrt", drift: float = 0.15,
                 resync: float = 0.05, plan_iterations: int = 20_000,
                 time_limit: float = 10.0, wrench_slack: float | None = None,
                 clearance: float | None = None, cable_slack: float | None = None,
                 tip_margin: float | None = None, lookahead: float = 0.0,
                 candidates: int = 1) -> None:
        from planners.expert import WRENCH_SLACK_PHYSICS
        from planners.registry import PLANNERS

        if planner not in PLANNERS:
            raise ValueError(f"planner = {planner!r}: unknown; expected one of "
                             f"{', '.join(PLANNERS)}")
        self.planner, self.drift, self.resync = planner, float(drift), float(resync)
        self.plan_iterations, self.time_limit = int(plan_iterations), float(time_limit)
        self.wrench_slack = WRENCH_SLACK_PHYSICS if wrench_slack is None else float(wrench_slack)
        self.clearance, self.cable_slack, self.tip_margin = clearance, cable_slack, tip_margin
        self.lookahead, self.candidates = float(lookahead), int(candidates)
        self.stats = LabelStats()
        self.tracker: Any = None
        self.tau = 0.0  # the plan's clock [s]
        self._wait = 0  # steps before a failed re-plan may be retried
        self._failed = 0  # failed plans in this episode

    def reset(self, scenario: Any, preset: Any, config: Any, rng: np.random.Generator) -> None:
        """A new episode on ``scenario``: plan from its start (seeds of plans drawn from
        ``rng``)."""
        self.scenario, self.preset, self.config, self.rng = scenario, preset, config, rng
        self.tracker, self.tau, self._wait, self._failed = None, 0.0, 0, 0
        t0 = time.perf_counter()
        self._plan(scenario)
        self.stats.label_time_s += time.perf_counter() - t0

    def _plan(self, scenario: Any) -> bool:
        """Plan ``scenario`` (the shortest of ``candidates`` successful plans); on success track
        the new plan from τ = 0."""
        from planners.expert import PlanTracker

        plans = [p for p in (self._search(scenario) for _ in range(self.candidates))
                 if p is not None]
        if not plans:
            self.stats.failed_plans += 1
            self._failed += 1
            self._wait = RETRY_AFTER if self._failed < MAX_FAILED_PLANS else 2**62
            return False
        plan = min(plans, key=base_path_length)
        self.tracker, self.tau = PlanTracker(plan, self.preset, self.config), 0.0
        return True

    def _search(self, scenario: Any) -> Any:
        """One planner search (its seed from the episode's generator): the plan, or ``None``
        without success (or with a start the planner rejects)."""
        from planners.collaborative import PlanOptions, plan_scenario
        from planners.validity import ROBUST_SLACK

        cable = ROBUST_SLACK[:2] if self.cable_slack is None else (self.cable_slack,) * 2
        slack = (*cable, max(ROBUST_SLACK[2], self.wrench_slack))
        seed = int(self.rng.integers(2**31))
        t0 = time.perf_counter()
        self.stats.plans += 1
        try:
            plan = plan_scenario(scenario, self.planner, seed=seed, time_limit=self.time_limit,
                                 preset=self.preset,
                                 options=PlanOptions(slack=slack, clearance=self.clearance,
                                                     tip_margin=self.tip_margin),
                                 max_iterations=self.plan_iterations)
        except ValueError:  # a start the planner rejects (inside its margins)
            plan = None
        self.stats.plan_time_s += time.perf_counter() - t0
        return plan if plan is not None and plan.success else None

    def label(self, state: dict[str, Any]) -> np.ndarray:
        """The expert's action ``(11,)`` in [−1, 1] at ``state`` (the env's ``state``), then the
        plan's clock advances one control step."""
        from mcdpr_gym.envs.core import ACTION_DIM

        t0 = time.perf_counter()
        self.stats.labels += 1
        self._wait = max(0, self._wait - 1)
        tr = self.tracker
        if tr is not None and max(tr.errors(self.tau, state)) > self.resync:
            dist = tracking_distance(state["bases"], state["ee"], tr.bases, tr.ee)
            k = nearest_sample(dist)
            if dist[k] > self.drift and self._wait == 0 and \
                    self._plan(start_at(self.scenario, state)):
                tr = self.tracker
            else:
                self.tau = float(tr.t[k])
                self.stats.retimes += 1
        elif tr is None and self._wait == 0 and self._plan(start_at(self.scenario, state)):
            tr = self.tracker
        if tr is None:
            action = np.zeros(ACTION_DIM, dtype=np.float32)
        else:
            action = tr.act(self.tau + self.lookahead, state)
            self.tau += self.config.control_dt
        self.stats.label_time_s += time.perf_counter() - t0
        return action


# -- configuration ----------------------------------------------------------------------------
def _check_int(name: str, value: Any, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ValueError(f"{name} = {value!r}: expected an integer >= {low}")


def _check_number(name: str, value: Any, low: float, high: float | None = None,
                  open_low: bool = False) -> None:
    ok = not isinstance(value, bool) and isinstance(value, (int, float)) and \
        np.isfinite(value) and (value > low if open_low else value >= low) and \
        (high is None or value <= high)
    if not ok:
        interval = f"{'(' if open_low else '['}{low}, {'inf)' if high is None else f'{high}]'}"
        raise ValueError(f"{name} = {value!r}: expected a number in {interval}")


@dataclass(frozen=True)
class DAggerConfig:
    """A DAgger run (units: ``drift``, ``resync`` [m]; ``time_limit`` [s])."""

    env_id: str = DEFAULT_ENV
    difficulty: int = 0  # the scenarios' graded level (mcdpr_gym.scenario.DIFFICULTIES)
    rounds: int = 10
    episodes_per_round: int = 20
    beta0: float = 1.0  # round 0's expert share (1: the expert's own rollouts)
    beta_decay: float = 0.5  # β_i = beta0 · beta_decay^i
    epochs: int = 10  # BC epochs over the whole dataset after each round
    batch_size: int = 256
    lr: float = 1e-3
    net: tuple[int, ...] = (128, 128)  # hidden layers of the policy (and value) network
    seed: int = 0  # rollouts' mixture draws, plan seeds, weights and batches
    first_seed: int = 0  # first scenario seed
    eval_episodes: int = 10  # learner-only episodes after each round (0: none)
    max_episode_steps: int | None = None  # override of the registered time limit
    planner: str = "adaptive-rrt"
    drift: float = 0.15
    resync: float = 0.05
    plan_iterations: int = 20_000
    time_limit: float = 10.0
    init: str | None = None  # an SB3 PPO zip (e.g. from mcdpr bc) as the first learner
    keep_best: bool = True  # return the round whose learner did best alone (later on ties)
    # the cautious, Markov teacher of level 2 (docs/learning.md, "DAgger at level 2"):
    lookahead: float = 0.0  # the expert tracks its plan this far ahead of τ [s]
    candidates: int = 1  # plans per search; the expert keeps the shortest
    clearance: float | None = None  # the expert's plans: bases beyond eq. 2, 3 [m]
    cable_slack: float | None = None  # the expert's plans: eq. 5, 6 slack at waypoints [m]
    noise: float = 0.0  # DART: std of Gaussian noise on the expert's executed actions
    standardize: bool = False  # the policy standardises its input (round 0's statistics)
    scene_obs: bool = False  # the policy sees agents.scene.SceneObservation (every obstacle)

    def __post_init__(self) -> None:
        from planners.registry import PLANNERS

        check_difficulty(self.difficulty, "difficulty")
        if self.planner not in PLANNERS:
            raise ValueError(f"planner = {self.planner!r}: unknown; expected one of "
                             f"{', '.join(PLANNERS)}")
        for name in ("rounds", "episodes_per_round", "epochs", "batch_size", "plan_iterations"):
            _check_int(name, getattr(self, name), 1)
        for name in ("seed", "first_seed", "eval_episodes"):
            _check_int(name, getattr(self, name), 0)
        if self.seed > MAX_SB3_SEED:  # it seeds SB3, which seeds NumPy's legacy generator
            raise ValueError(f"seed = {self.seed}: expected at most 2^32 - 1")
        if self.max_episode_steps is not None:
            _check_int("max_episode_steps", self.max_episode_steps, 1)
        _check_number("beta0", self.beta0, 0.0, 1.0)
        _check_number("beta_decay", self.beta_decay, 0.0, 1.0)
        _check_int("candidates", self.candidates, 1)
        _check_number("lookahead", self.lookahead, 0.0)
        _check_number("noise", self.noise, 0.0, 1.0)
        for name in ("clearance", "cable_slack"):
            if getattr(self, name) is not None:
                _check_number(name, getattr(self, name), 0.0, 0.5)
        for name in ("lr", "drift", "time_limit"):
            _check_number(name, getattr(self, name), 0.0, open_low=True)
        _check_number("resync", self.resync, 0.0, self.drift, open_low=True)
        if not isinstance(self.net, tuple) or not self.net or any(
                isinstance(n, bool) or not isinstance(n, int) or n < 1 for n in self.net):
            raise ValueError(f"net = {self.net!r}: expected a non-empty tuple of layer widths "
                             ">= 1, e.g. (128, 128)")
        last = max(self.train_seeds(self.rounds - 1)[-1], self.eval_seeds()[-1]
                   if self.eval_episodes else 0)
        if last >= HELD_OUT_FIRST_SEED:
            raise ValueError(f"first_seed = {self.first_seed}: the run's scenario seeds reach "
                             f"{last}, into the benchmark's held-out seeds (from "
                             f"{HELD_OUT_FIRST_SEED}); expected first_seed + "
                             f"{EVAL_OFFSET} + eval_episodes <= {HELD_OUT_FIRST_SEED}")
        if self.rounds * self.episodes_per_round > EVAL_OFFSET:
            raise ValueError(f"rounds = {self.rounds}: rounds * episodes_per_round must be at "
                             f"most {EVAL_OFFSET} (the evaluation seeds follow)")
        for name in ("keep_best", "standardize", "scene_obs"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} = {getattr(self, name)!r}: expected True or False")
        if self.init is not None and not Path(self.init).is_file():
            raise ValueError(f"init = {self.init!r}: no such model file")

    def beta(self, round_: int) -> float:
        """The expert's share of the actions in round ``round_``."""
        return float(self.beta0 * self.beta_decay ** round_)

    def train_seeds(self, round_: int) -> range:
        """The scenario seeds of round ``round_``'s rollouts."""
        start = self.first_seed + round_ * self.episodes_per_round
        return range(start, start + self.episodes_per_round)

    def eval_seeds(self) -> range:
        """The scenario seeds of the learner-only evaluation after each round."""
        start = self.first_seed + EVAL_OFFSET
        return range(start, start + self.eval_episodes)


# -- rollouts -----------------------------------------------------------------------------------
Policy = Callable[[np.ndarray], np.ndarray]


def expert_generator(run_seed: int, scenario_seed: int) -> np.random.Generator:
    """The generator of the expert's plan seeds in one episode: a function of the run's and
    the scenario's seeds only, so the labels of a state sequence do not depend on the mixture's
    draws or on the episodes before."""
    return np.random.default_rng([run_seed, scenario_seed])


def rollout(env: Any, labeller: PlanLabeller | None, policy: Policy | None, beta: float,
            rng: np.random.Generator, seed: int,
            expert_rng: np.random.Generator | None = None, noise: float = 0.0
            ) -> dict[str, Any]:
    """One episode on the scenario of ``seed``: at each step the expert's label (when there is
    a ``labeller``; its plan seeds from ``expert_rng``) and the action executed (the label with
    probability ``beta``, drawn from ``rng``, else the learner's; an executed label gets
    Gaussian noise of std ``noise`` from ``rng``, clipped to the action space: DART, Laskey
    et al. 2017, the label stays clean). Arrays ``obs (T, D)``,
    ``actions (T, 11)`` (the labels), ``learner (T,)`` (the learner's action was executed) and
    the episode's ``termination``."""
    obs, _ = env.reset(seed=seed, options={"scenario_seed": seed})
    u = env.unwrapped
    if labeller is not None:
        if expert_rng is None:
            raise ValueError("rollout: expert_rng: expected a Generator with a labeller")
        labeller.reset(u.scenario, u.active_preset, u.config, expert_rng)
    rows_obs, labels, learner = [], [], []
    while True:
        label = None if labeller is None else labeller.label(u.state)
        use_learner = policy is not None and not bool(rng.random() < beta)
        if policy is not None and use_learner:
            a = np.asarray(policy(obs), dtype=np.float32)
        elif label is not None:
            a = label if noise == 0.0 else np.clip(
                label + noise * rng.standard_normal(label.shape), -1.0, 1.0).astype(np.float32)
        else:
            raise ValueError("rollout: an expert step without a labeller")
        rows_obs.append(np.asarray(obs, dtype=np.float32))
        labels.append(label if label is not None else np.full(11, np.nan, np.float32))
        learner.append(use_learner)
        obs, _, term, trunc, info = env.step(a)
        if term or trunc:
            break
    return {"obs": np.stack(rows_obs), "actions": np.stack(labels).astype(np.float32),
            "learner": np.asarray(learner, dtype=bool),
            "termination": info["termination"] or "time limit"}


def sb3_policy(model: Any) -> Policy:
    """The deterministic action of an SB3 model."""
    return lambda obs: model.predict(obs, deterministic=True)[0]


def empty_dataset(obs_dim: int) -> dict[str, np.ndarray]:
    """A dataset without rows (:data:`DATASET_KEYS`)."""
    return {"obs": np.zeros((0, obs_dim), np.float32), "actions": np.zeros((0, 11), np.float32),
            "round": np.zeros(0, np.int32), "seed": np.zeros(0, np.int64),
            "step": np.zeros(0, np.int32), "learner": np.zeros(0, bool)}


def episode_rows(ep: dict[str, Any], round_: int, seed: int) -> dict[str, np.ndarray]:
    """A rollout's rows in the dataset's layout."""
    n = len(ep["obs"])
    return {"obs": ep["obs"], "actions": ep["actions"], "round": np.full(n, round_, np.int32),
            "seed": np.full(n, seed, np.int64), "step": np.arange(n, dtype=np.int32),
            "learner": ep["learner"]}


def aggregate(dataset: dict[str, np.ndarray], rows: list[dict[str, np.ndarray]]
              ) -> dict[str, np.ndarray]:
    """``dataset`` with ``rows`` appended (a new dict)."""
    return {k: np.concatenate([dataset[k], *(r[k] for r in rows)]) for k in DATASET_KEYS}


def dataset_digest(dataset: dict[str, np.ndarray]) -> str:
    """sha256 (hex) of the dataset's arrays: dtype, shape and bytes, in :data:`DATASET_KEYS`
    order."""
    h = hashlib.sha256()
    for k in DATASET_KEYS:
        a = np.ascontiguousarray(dataset[k])
        h.update(f"{k}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


# -- the loop -------------------------------------------------------------------------------------
@dataclass
class DAggerResult:
    model: Any  # the SB3 PPO model: the last round's, or with keep_best the best round's
    dataset: dict[str, np.ndarray]
    history: list[dict[str, Any]] = field(default_factory=list)  # one row per round
    config: DAggerConfig | None = None
    chosen_round: int = -1  # the round whose policy ``model`` has


def _make_env(cfg: DAggerConfig) -> Any:
    import gymnasium as gym

    import mcdpr_gym  # noqa: F401  (registers the envs)

    kwargs: dict[str, Any] = {"difficulty": cfg.difficulty}
    if cfg.max_episode_steps is not None:
        kwargs["max_episode_steps"] = cfg.max_episode_steps
    env = gym.make(cfg.env_id, **kwargs)
    if cfg.scene_obs:
        from agents.scene import SceneObservation

        env = SceneObservation(env)
    return env


def _bar(total: int, desc: str, progress: bool) -> Any:
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="episode", disable=not progress, leave=False)


def run_dagger(cfg: DAggerConfig, progress: bool = True,
               on_round: Callable[[dict[str, Any]], None] | None = None) -> DAggerResult:
    """Run ``cfg.rounds`` rounds of DAgger; ``on_round`` gets each round's history row."""
    import torch

    from agents.bc import load_ppo, make_model, standardizer_kwargs, train_bc

    torch.manual_seed(cfg.seed)
    env = _make_env(cfg)
    rng, eval_rng = np.random.default_rng(cfg.seed).spawn(2)  # rollouts; evaluations
    labeller = PlanLabeller(cfg.planner, cfg.drift, cfg.resync, cfg.plan_iterations,
                            cfg.time_limit, clearance=cfg.clearance,
                            cable_slack=cfg.cable_slack, lookahead=cfg.lookahead,
                            candidates=cfg.candidates)
    policy_kwargs: dict[str, Any] = {"net_arch": list(cfg.net)}
    model = load_ppo(cfg.init, env) if cfg.init else None
    dataset = empty_dataset(int(env.observation_space.shape[0]))
    history: list[dict[str, Any]] = []
    best: tuple[float, int, Any] = (-1.0, -1, None)  # eval success, round, policy weights
    for i in range(cfg.rounds):
        beta = cfg.beta(i)
        policy = None if model is None else sb3_policy(model)
        before = dataclasses.replace(labeller.stats)
        t0 = time.perf_counter()
        rows, ends = [], []
        with _bar(cfg.episodes_per_round, f"dagger round {i} (β={beta:.3f})", progress) as bar:
            for seed in cfg.train_seeds(i):
                ep = rollout(env, labeller, policy, 1.0 if policy is None else beta, rng, seed,
                             expert_generator(cfg.seed, seed), cfg.noise)
                rows.append(episode_rows(ep, i, seed))
                ends.append(ep["termination"])
                bar.update()
        rollout_s = time.perf_counter() - t0
        dataset = aggregate(dataset, rows)
        t1 = time.perf_counter()
        if model is None:
            if cfg.standardize:
                policy_kwargs.update(standardizer_kwargs(dataset["obs"]))
            model = make_model("ppo", env, cfg.seed, policy_kwargs=policy_kwargs)
        fit = train_bc(dataset["obs"], dataset["actions"], env, algo="ppo", epochs=cfg.epochs,
                       batch_size=cfg.batch_size, lr=cfg.lr, seed=cfg.seed + i, model=model)
        train_s = time.perf_counter() - t1
        evals = [rollout(env, None, sb3_policy(model), 0.0, eval_rng, s)["termination"]
                 for s in cfg.eval_seeds()]
        new = sum(len(r["obs"]) for r in rows)
        spent = labeller.stats.minus(before)
        row = {"round": i, "beta": beta, "episodes": len(rows), "new_rows": new,
               "rows": len(dataset["obs"]),
               "learner_share": float(np.mean(np.concatenate([r["learner"] for r in rows]))),
               "rollout_success": float(np.mean([e == "success" for e in ends])),
               "eval_success": float(np.mean([e == "success" for e in evals])) if evals
               else float("nan"),
               "eval_ends": dict(sorted(Counter(evals).items())),
               "loss_first": fit.losses[0], "loss_last": fit.losses[-1],
               "rollout_s": rollout_s, "train_s": train_s,
               **{f"expert_{k}": v for k, v in dataclasses.asdict(spent).items()}}
        history.append(row)
        if cfg.keep_best and cfg.eval_episodes and row["eval_success"] >= best[0]:
            best = (row["eval_success"], i, copy.deepcopy(model.policy.state_dict()))
        if on_round is not None:
            on_round(row)
    env.close()
    chosen = cfg.rounds - 1
    if best[2] is not None and model is not None:
        model.policy.load_state_dict(best[2])
        chosen = best[1]
    return DAggerResult(model, dataset, history, cfg, chosen)


def save_dagger(result: DAggerResult, model_path: str | Path, work_dir: str | Path
                ) -> dict[str, Path]:
    """The model (SB3 zip, as :func:`agents.bc.save_bc`), and in ``work_dir``
    ``dataset.npz``, ``history.json`` (config, digest, rounds) and ``learning_curve.png``."""
    from agents.bc import BCResult, save_bc
    from mcdpr_gym.io import write_json_atomic, write_npz_atomic

    work = Path(work_dir)
    work.mkdir(parents=True, exist_ok=True)
    paths = {"model": save_bc(BCResult(result.model), model_path),
             "dataset": write_npz_atomic(work / "dataset.npz", result.dataset)}
    doc = {"config": None if result.config is None else
           {k: (list(v) if isinstance(v, tuple) else v)
            for k, v in dataclasses.asdict(result.config).items()},
           "dataset_sha256": dataset_digest(result.dataset),
           "chosen_round": result.chosen_round, "rounds": result.history}
    paths["history"] = write_json_atomic(work / "history.json", json.loads(json.dumps(doc)))
    paths["curve"] = plot_history(result.history, work / "learning_curve.png")
    return paths


def plot_history(history: list[dict[str, Any]], path: Path) -> Path:
    """Success per round (the β-mixture's rollouts and the learner alone) against the
    dataset's rows and the expert's cumulative labelling time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from mcdpr_gym.io import atomic_target

    rows = [h["rows"] for h in history]
    expert_s = np.cumsum([h["expert_label_time_s"] for h in history])
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.5), sharey=True)
    for ax, x, label in ((axes[0], rows, "dataset rows (labelled states)"),
                         (axes[1], expert_s, "expert labelling time, cumulative [s]")):
        ax.plot(x, [100 * h["rollout_success"] for h in history], "o-",
                label="rollouts (β-mixture)")
        ax.plot(x, [100 * h["eval_success"] for h in history], "s-", label="learner alone")
        ax.set(xlabel=label, ylim=(-5, 105))
    axes[0].set_ylabel("success [%]")
    axes[0].legend(fontsize=8)
    fig.suptitle("DAgger with the planner expert", fontsize=10)
    fig.tight_layout()
    with atomic_target(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    plt.close(fig)
    return path
