"""RL baselines with stable-baselines3: PPO and SAC on the flat envs, SAC+HER on the
goal-conditioned ones.

Hyperparameters come from ``agents/hyperparams/{algo}.yml`` (rl-zoo3's layout: one entry per env
id, ``n_envs``, ``n_timesteps``, ``policy`` and the algorithm's keyword arguments; YAML mappings
where rl-zoo3 evaluates strings). A run writes to ``runs/{env}__{algo}__{seed}__{time}/``: the
final model, the best model and evaluations of ``EvalCallback``, checkpoints, TensorBoard logs and
the hyperparameters used.

``num_envs`` (``mcdpr train --num-envs N``) steps N envs together: for an env with a native
vector env (the kinematic ids) one :class:`mcdpr_gym.envs.vector.MCDPRVectorEnv` behind SB3's
``VecEnv`` interface (:mod:`agents.sb3_vec`: one compiled call per step, no process or Python
object per env), for the others SB3's ``DummyVecEnv`` of N envs. Without it, the YAML's
``n_envs`` envs run in a ``DummyVecEnv`` as before.

``difficulty`` (``--difficulty K``) trains on the graded tasks of
:data:`mcdpr_gym.scenario.DIFFICULTIES` (0 the easiest … 3 the paper task, the default);
``curriculum`` (``--curriculum RATE``) starts there (level 0 unless ``--difficulty`` says
otherwise) and raises the level of the training and evaluation envs by one whenever the success
rate of the last ``curriculum_window`` finished training episodes (``--curriculum-window``,
default 100) reaches RATE
(:class:`Curriculum`; the level is logged as ``curriculum/difficulty``).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from agents.bc import MAX_SB3_SEED
from mcdpr_gym.cli import UserError
from mcdpr_gym.scenario import MAX_DIFFICULTY, check_difficulty

ALGOS = ("ppo", "sac", "her")


def load_hyperparams(algo: str, env_id: str) -> dict[str, Any]:
    """The YAML entry of ``env_id`` in ``hyperparams/{algo}.yml`` (a copy)."""
    import yaml

    if algo not in ALGOS:
        raise ValueError(f"--algo {algo!r}: expected one of {', '.join(ALGOS)}")
    text = resources.files("agents").joinpath("hyperparams").joinpath(f"{algo}.yml").read_text()
    table = yaml.safe_load(text) or {}
    if env_id not in table:
        raise ValueError(f"--env {env_id!r}: no {algo} hyperparameters; expected one of "
                         f"{', '.join(table)}")
    return dict(table[env_id])


@dataclass(frozen=True)
class TrainConfig:
    algo: str
    env_id: str
    steps: int  # total env steps
    seed: int = 0
    eval_freq: int = 5000  # env steps between evaluations (0: none)
    eval_episodes: int = 5
    checkpoint_freq: int = 10000  # env steps between checkpoints (0: none)
    max_episode_steps: int | None = None  # override of the registered time limit
    runs_dir: str = "runs"
    progress_bar: bool = True
    init: str | None = None  # an SB3 zip (e.g. behaviour cloning) to start from
    overrides: dict[str, Any] | None = None  # hyperparameters replacing the YAML's (n_envs too)
    num_envs: int | None = None  # envs stepped together (native vector env where there is one)
    difficulty: int | None = None  # graded task 0 … 3 (None: 3, the paper task; 0 with curriculum)
    curriculum: float | None = None  # raise the level at this recent success rate (None: off)
    curriculum_window: int = 100  # finished training episodes the success rate is taken over

    @property
    def start_difficulty(self) -> int:
        """The level training starts at."""
        if self.difficulty is not None:
            return self.difficulty
        return 0 if self.curriculum is not None else MAX_DIFFICULTY

    def __post_init__(self) -> None:
        if self.difficulty is not None:
            check_difficulty(self.difficulty, "--difficulty")
        if self.curriculum is not None and (
                isinstance(self.curriculum, bool) or not isinstance(self.curriculum, (int, float))
                or not 0.0 < self.curriculum <= 1.0):
            raise ValueError(f"--curriculum = {self.curriculum!r}: expected a success rate in "
                             "(0, 1], e.g. 0.8")
        if isinstance(self.curriculum_window, bool) or not isinstance(
                self.curriculum_window, int) or self.curriculum_window < 1:
            raise ValueError(f"--curriculum-window = {self.curriculum_window!r}: expected an "
                             "integer >= 1")
        if self.num_envs is not None and (isinstance(self.num_envs, bool) or not isinstance(
                self.num_envs, int) or self.num_envs < 1):
            raise ValueError(f"--num-envs = {self.num_envs!r}: expected an integer >= 1")
        for name in ("steps", "eval_episodes"):
            if getattr(self, name) < 1:
                raise ValueError(f"--{name.replace('_', '-')} = {getattr(self, name)}: "
                                 "expected an integer >= 1")
        for name in ("eval_freq", "checkpoint_freq", "seed"):
            if getattr(self, name) < 0:
                raise ValueError(f"--{name.replace('_', '-')} = {getattr(self, name)}: "
                                 "expected a non-negative integer")
        if self.seed > MAX_SB3_SEED:
            raise ValueError(f"--seed = {self.seed}: expected at most 2^32 - 1 (SB3 seeds "
                             "NumPy's legacy generator)")
        if self.max_episode_steps is not None and self.max_episode_steps < 1:
            raise ValueError(f"--max-episode-steps = {self.max_episode_steps}: expected an "
                             "integer >= 1")


@dataclass
class Curriculum:
    """Raise the difficulty ``level`` by one (to at most 3) whenever the success rate of the
    last ``window`` finished episodes reaches ``threshold``; the window starts afresh at every
    new level."""

    level: int
    threshold: float
    window: int = 20
    outcomes: deque[bool] = field(default_factory=deque)

    def record(self, success: bool) -> int | None:
        """Count one finished episode; the new level when it rises, else None."""
        self.outcomes.append(bool(success))
        while len(self.outcomes) > self.window:
            self.outcomes.popleft()
        if self.level >= MAX_DIFFICULTY or len(self.outcomes) < self.window \
                or sum(self.outcomes) < self.threshold * self.window:
            return None
        self.level += 1
        self.outcomes.clear()
        return self.level


def curriculum_callback(curriculum: Curriculum, envs: list[Any]) -> Any:
    """An SB3 callback feeding :class:`Curriculum` the training episodes' ``is_success``; at
    a new level it calls ``set_difficulty`` on every env of ``envs`` (``VecEnv``s) through
    ``env_method``."""
    from stable_baselines3.common.callbacks import BaseCallback

    class CurriculumCallback(BaseCallback):
        def _on_step(self) -> bool:
            for done, info in zip(self.locals["dones"], self.locals["infos"], strict=True):
                level = curriculum.record(bool(info.get("is_success", False))) if done else None
                if level is not None:
                    for env in envs:
                        env.env_method("set_difficulty", level)
                if done:
                    self.logger.record("curriculum/difficulty", curriculum.level)
            return True

    return CurriculumCallback()


def _algorithm(algo: str, hp: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
    from stable_baselines3 import PPO, SAC, HerReplayBuffer

    if hp.get("replay_buffer_class") == "HerReplayBuffer":
        hp["replay_buffer_class"] = HerReplayBuffer
    return (PPO if algo == "ppo" else SAC), hp


def _plain(value: Any) -> Any:
    """``value`` for ``hyperparams.yml``: classes (an activation, a replay buffer) by name,
    tuples as lists, inside mappings and lists too."""
    if isinstance(value, type):
        return value.__name__
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def check_hyperparams(cls: Any, overrides: dict[str, Any]) -> None:
    """:class:`UserError` naming ``--hp KEY`` for an override that the algorithm ``cls`` (PPO or
    SAC) has no parameter for."""
    import inspect

    ours = {"self", "policy", "env", "device", "seed", "tensorboard_log", "verbose"}
    known = {p for p in inspect.signature(cls.__init__).parameters if not p.startswith("_")}
    for key in overrides:
        if key in ("n_envs", "n_timesteps", "policy"):  # the YAML's keys besides the algorithm's
            continue
        if key in ours or key not in known:
            raise UserError(f"--hp {key}: not a {cls.__name__} hyperparameter that --hp sets "
                            f"(expected one of {', '.join(sorted(known - ours))})")


def _model(cfg: TrainConfig, cls: Any, policy: str, hp: dict[str, Any], env: Any,
           tb: str) -> Any:
    """The model to train: a new one with ``hp``, or ``cfg.init`` loaded with ``hp`` applied
    (all but ``policy_kwargs``: the network is the loaded one's). :class:`UserError` naming
    ``--init`` or ``--hp`` when SB3 refuses the file or the values the user gave; with the
    YAML's values alone, SB3's error is a bug and shows as one."""
    from agents.bc import SB3_LOAD_ERRORS

    given = cfg.overrides or {}
    keys = ", ".join(f"{k}={v!r}" for k, v in given.items())
    if cfg.init:
        network = sorted({"policy", "policy_kwargs"} & set(given))
        if network:
            raise UserError(f"--hp {', '.join(network)}: with --init the network is the initial "
                            "model's; leave these out")
        settings = {k: v for k, v in hp.items() if k != "policy_kwargs"}
        try:
            return cls.load(cfg.init, env=env, device="cpu", seed=cfg.seed, tensorboard_log=tb,
                            **settings)
        except SB3_LOAD_ERRORS as exc:
            with_hp = f" with --hp {keys}" if given else ""
            raise UserError(f"--init {cfg.init}{with_hp}: SB3 cannot train it as a "
                            f"{cls.__name__} model on this env ({type(exc).__name__}: "
                            f"{exc})") from None
    try:
        return cls(policy, env, seed=cfg.seed, device="cpu", verbose=0, tensorboard_log=tb, **hp)
    except SB3_LOAD_ERRORS as exc:
        if not given:
            raise  # the YAML's own values: a bug, not the user's input
        raise UserError(f"--hp {keys}: refused by {cls.__name__} ({type(exc).__name__}: "
                        f"{exc})") from None


def _make_env(cfg: TrainConfig, n_envs: int, seed: int) -> Any:
    """The training (or evaluation) ``VecEnv`` of ``n_envs`` monitored envs: the native vector
    env behind :class:`agents.sb3_vec.NativeVecEnv` when ``cfg.num_envs`` is set and the env has
    one, else SB3's ``DummyVecEnv`` seeded ``seed, seed + 1, …``."""
    from stable_baselines3.common.env_util import make_vec_env

    kwargs: dict[str, Any] = {"difficulty": cfg.start_difficulty}
    if cfg.max_episode_steps is not None:
        kwargs["max_episode_steps"] = cfg.max_episode_steps
    if uses_native_vec_env(cfg):
        from agents.sb3_vec import make_native_vec_env

        return make_native_vec_env(cfg.env_id, n_envs, seed=seed, **kwargs)
    return make_vec_env(_EnvFactory(cfg.env_id, kwargs), n_envs=n_envs, seed=seed)


def uses_native_vec_env(cfg: TrainConfig) -> bool:
    """Whether :func:`train` steps ``cfg``'s envs in one native vector env."""
    from agents.sb3_vec import has_native_vector_env

    return cfg.num_envs is not None and has_native_vector_env(cfg.env_id)


@dataclass(frozen=True)
class _EnvFactory:
    """A picklable env constructor (``SubprocVecEnv`` needs one)."""

    env_id: str
    kwargs: dict[str, Any]

    def __call__(self) -> Any:
        import gymnasium as gym

        import mcdpr_gym  # noqa: F401  (registers the envs)

        return gym.make(self.env_id, **self.kwargs)


def run_dir(cfg: TrainConfig) -> Path:
    """``runs/{env}__{algo}__{seed}__{unix time}`` (CleanRL's naming)."""
    name = cfg.env_id.replace("/", "_")
    return Path(cfg.runs_dir) / f"{name}__{cfg.algo}__{cfg.seed}__{int(time.time())}"


@dataclass
class Run:
    """What :func:`prepare` builds for :func:`train`: the model and its envs, and what
    ``hyperparams.yml`` records (the network of an ``--init`` model, the settings applied)."""

    out: Path
    model: Any
    env: Any
    eval_env: Any
    n_envs: int
    policy: str
    hp: dict[str, Any]


def prepare(cfg: TrainConfig) -> Run:
    """The envs and the model of ``cfg``, built before any training and before the run folder
    exists: :class:`UserError` naming the flag for hyperparameters, or an ``--init`` file, that
    SB3 refuses."""
    hp = {**load_hyperparams(cfg.algo, cfg.env_id), **(cfg.overrides or {})}
    n_envs = int(hp.pop("n_envs", 1))
    if cfg.num_envs is not None:
        n_envs = cfg.num_envs
    hp.pop("n_timesteps", None)
    policy = hp.pop("policy", "MlpPolicy")
    cls, hp = _algorithm(cfg.algo, hp)
    check_hyperparams(cls, cfg.overrides or {})
    out = run_dir(cfg)
    env = _make_env(cfg, n_envs, cfg.seed)
    eval_env = _make_env(cfg, 1, cfg.seed + 10_000)  # other scenarios than training's
    try:
        model = _model(cfg, cls, policy, hp, env, str(out / "tb"))
    except ValueError:
        env.close()
        eval_env.close()
        raise
    if cfg.init:  # the network is the initial model's; the algorithm's settings are hp's
        policy, hp = type(model.policy).__name__, {**hp, "policy_kwargs": model.policy_kwargs}
    return Run(out, model, env, eval_env, n_envs, policy, hp)


def train(cfg: TrainConfig, run: Run | None = None) -> Path:
    """Train (``run``: what :func:`prepare` built for ``cfg``; default: built here) and
    return the run folder (``model.zip`` inside)."""
    import yaml
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

    from agents.bc import save_sb3
    from mcdpr_gym.io import write_text_atomic

    run = prepare(cfg) if run is None else run
    out, model, env, eval_env, n_envs = run.out, run.model, run.env, run.eval_env, run.n_envs
    out.mkdir(parents=True, exist_ok=False)
    write_text_atomic(out / "hyperparams.yml", yaml.safe_dump(
        {"algo": cfg.algo, "env": cfg.env_id, "steps": cfg.steps, "seed": cfg.seed,
         "n_envs": n_envs, "vec_env": "native" if uses_native_vec_env(cfg) else "dummy",
         "difficulty": cfg.start_difficulty, "curriculum": cfg.curriculum,
         "curriculum_window": cfg.curriculum_window, "init": cfg.init, "policy": run.policy,
         **{k: _plain(v) for k, v in run.hp.items()}}))
    callbacks: list[BaseCallback] = []
    if cfg.curriculum is not None:
        callbacks.append(curriculum_callback(
            Curriculum(cfg.start_difficulty, cfg.curriculum, cfg.curriculum_window),
            [env, eval_env]))
    if cfg.eval_freq:
        callbacks.append(EvalCallback(eval_env, n_eval_episodes=cfg.eval_episodes,
                                      eval_freq=max(1, cfg.eval_freq // n_envs),
                                      best_model_save_path=str(out), log_path=str(out),
                                      deterministic=True, verbose=0))
    if cfg.checkpoint_freq:
        callbacks.append(CheckpointCallback(save_freq=max(1, cfg.checkpoint_freq // n_envs),
                                            save_path=str(out / "checkpoints"),
                                            name_prefix=cfg.algo))
    model.learn(total_timesteps=cfg.steps, callback=callbacks,
                progress_bar=cfg.progress_bar, tb_log_name=cfg.algo)
    save_sb3(model, out / "model.zip")
    env.close()
    eval_env.close()
    return out
