"""The learning layer's ``mcdpr`` commands: ``demos``, ``bc``, ``dagger``, ``train`` and
``benchmark``.
Discovered by :mod:`mcdpr_gym.cli` by name."""

from __future__ import annotations

import argparse
import importlib
import math
from pathlib import Path
from typing import Any

from mcdpr_gym.cli import DefaultsHelpFormatter, user_input
from mcdpr_gym.io import check_folder_name
from mcdpr_gym.scenario import MAX_DIFFICULTY, MAX_SEED, check_difficulty
from planners.cli import (
    add_execution_args,
    check_execution_args,
    check_seed,
    check_writable_dir,
    execution_kwargs,
    execution_label,
)


def _check_episodes(args: argparse.Namespace) -> range:
    """The scenario seeds of ``--episodes`` and ``--first-seed``; ``ValueError`` when bad."""
    if args.episodes < 1:
        raise ValueError(f"--episodes = {args.episodes}: expected an integer >= 1")
    first = check_seed(args.first_seed, "--first-seed")
    if first + args.episodes - 1 > MAX_SEED:
        raise ValueError(f"--first-seed {first} with --episodes {args.episodes}: the last "
                         "scenario seed would pass 2^64 - 1")
    return range(first, first + args.episodes)


def _need_learn_extra(*modules: str) -> None:
    """``ValueError`` naming the first of ``modules`` (default: SB3 and PyYAML) not installed."""
    for name in modules or ("stable_baselines3", "yaml"):
        try:
            importlib.import_module(name)
        except ModuleNotFoundError as exc:
            raise ValueError(f"{exc.name} is not installed; pip install 'mcdpr-gym[learn]' "
                             "(after pip install torch==2.13.0 for the CPU build)") from None


def cmd_demos(args: argparse.Namespace) -> int:
    """Collect expert demonstrations into a Minari dataset."""
    with user_input():
        seeds = _check_episodes(args)
        check_execution_args(args)
        check_difficulty(args.difficulty, "--difficulty")
        _need_learn_extra("minari", "h5py")
        from agents.demos import check_new_dataset, default_work_dir
        from planners.registry import PLANNERS

        check_new_dataset(args.out, "--out")
        if args.planner not in PLANNERS:
            raise ValueError(f"--planner {args.planner!r}: unknown; expected one of "
                             f"{', '.join(PLANNERS)}")
        if not (math.isfinite(args.time_limit) and args.time_limit > 0.0):
            raise ValueError(f"--time-limit = {args.time_limit}: expected a positive number "
                             "of seconds")
        _check_flat_env(args.env).close()
        work = check_writable_dir(args.work or str(default_work_dir(args.out)), "--work")
        from agents.demos import collect_demos

        st = collect_demos(args.out, seeds, env_id=args.env, planner=args.planner,
                           expert_options={"time_limit": args.time_limit},
                           progress=not args.quiet, work_dir=work, difficulty=args.difficulty,
                           **execution_kwargs(args))
    print(f"mcdpr demos: wrote dataset {st.dataset_id}: {st.episodes} episodes, {st.steps} steps; "
          f"planner found a plan in {st.expert_successes}, goal reached in {st.goal_reached}")
    for seed, error in st.errors.items():
        print(f"  scenario {seed}: raised, not in the dataset: {error}")
    print(f"  episode files and journal in {st.work_dir} ({execution_label(args)})")
    print(f"  load it with minari.load_dataset({st.dataset_id!r})")
    return 0


def _key_value(text: str) -> tuple[str, Any]:
    import yaml

    key, sep, value = text.partition("=")
    if not sep or not key:
        raise ValueError(f"--hp {text!r}: expected KEY=VALUE, e.g. n_steps=64")
    return key, yaml.safe_load(value)


def cmd_train(args: argparse.Namespace) -> int:
    """Train an SB3 agent; print the run folder."""
    with user_input():
        _need_learn_extra()
        from agents.train import TrainConfig, load_hyperparams, prepare, train

        load_hyperparams(args.algo, args.env)  # bad --algo / --env: exit 2 before any work
        if args.init is not None and not any(
                p.is_file() for p in (Path(args.init), Path(f"{args.init}.zip"))):
            raise ValueError(f"--init {args.init}: no such model file")
        overrides = dict(_key_value(text) for text in args.hp)
        check_folder_name(args.runs_dir, "--runs-dir")
        cfg = TrainConfig(algo=args.algo, env_id=args.env, steps=args.steps, seed=args.seed,
                          eval_freq=args.eval_freq, eval_episodes=args.eval_episodes,
                          checkpoint_freq=args.checkpoint_freq,
                          max_episode_steps=args.max_episode_steps, runs_dir=args.runs_dir,
                          progress_bar=not args.quiet, init=args.init, overrides=overrides,
                          num_envs=args.num_envs, difficulty=args.difficulty,
                          curriculum=args.curriculum, curriculum_window=args.curriculum_window)
    run = prepare(cfg)  # the envs and the model: a bad --hp or --init is a UserError here
    with user_input():
        check_writable_dir(args.runs_dir, "--runs-dir")
    out = train(cfg, run)
    print(f"mcdpr train: {args.algo} on {args.env} for {args.steps} steps; run folder {out}")
    print(f"  model {out / 'model.zip'}; TensorBoard: tensorboard --logdir {out / 'tb'}")
    return 0


def cmd_bc(args: argparse.Namespace) -> int:
    """Behaviour cloning from a Minari dataset into an SB3 policy."""
    with user_input():
        _need_learn_extra()
        from agents.bc import MAX_SB3_SEED, load_demos, save_bc, train_bc

        for flag, value in (("--epochs", args.epochs), ("--batch-size", args.batch_size)):
            if value < 1:
                raise ValueError(f"{flag} = {value}: expected an integer >= 1")
        net = _net(args.net)
        if any(n < 1 for n in net):
            raise ValueError(f"--net {args.net!r}: expected layer widths >= 1")
        if not 0 <= args.seed <= MAX_SB3_SEED:
            raise ValueError(f"--seed = {args.seed}: expected an integer in [0, 2^32 - 1]")
        out = _check_model_out(args.out, "--out")
        obs, actions = load_demos(args.dataset)
        env = _check_env_for(args.env, obs.shape[1:], actions.shape[1:])
    kwargs = {"policy_kwargs": {"net_arch": list(net)}}
    res = train_bc(obs, actions, env, algo=args.algo, epochs=args.epochs, seed=args.seed,
                   batch_size=args.batch_size, model_kwargs=kwargs, progress=not args.quiet)
    path = save_bc(res, out)
    print(f"mcdpr bc: {len(obs)} expert steps, loss {res.losses[0]:.4f} -> {res.losses[-1]:.4f} "
          f"over {args.epochs} epochs; wrote {path}")
    print(f"  warm-start RL with: mcdpr train --algo {args.algo} --env {args.env} --init {path}")
    return 0


def _check_model_out(out: str, flag: str, source: str | None = None) -> Path:
    """The model file that ``--out`` ``out`` writes (:func:`agents.bc.model_path`: ``.zip``
    added), checked before any training: a file name in a writable folder, not a folder, not a
    link to nothing, not the input model ``source``; ``ValueError`` naming ``flag``."""
    from agents.bc import model_path
    from mcdpr_gym.io import check_distinct, check_output_file, check_output_name

    check_output_name(out, flag)  # a trailing '/' or a folder, before the suffix hides it
    real = model_path(out)
    check_output_file(real, flag)
    if source is not None:
        for src in (source, f"{source}.zip"):
            check_distinct(real, src, flag)
    return real


def _check_flat_env(env_id: str) -> Any:
    """The env ``env_id`` made: a registered env with a flat (Box) observation, what a dataset
    of demonstrations stores; ``ValueError`` naming ``--env`` otherwise."""
    import gymnasium as gym

    from mcdpr_gym.envs import check_env_id

    check_env_id(env_id)
    try:
        env = gym.make(env_id)
    except ValueError as exc:  # a registered id that does not build: a bug, not the input
        raise RuntimeError(f"gym.make({env_id!r}): {exc}") from exc
    if not isinstance(env.observation_space, gym.spaces.Box):
        env.close()
        raise ValueError(f"--env {env_id!r}: its observation space is a "
                         f"{type(env.observation_space).__name__}; expected a flat (Box) "
                         "observation, e.g. mcdpr_gym/MCDPRKinematic-v0")
    return env


def _check_env_for(env_id: str, obs_shape: tuple[int, ...], act_shape: tuple[int, ...]) -> Any:
    """The env ``env_id`` made, for a policy of observations ``obs_shape`` and actions
    ``act_shape``: a registered id with flat (Box) spaces of those shapes; ``ValueError``
    naming ``--env`` otherwise."""
    import gymnasium as gym

    env = _check_flat_env(env_id)
    spaces = (("observation", env.observation_space, obs_shape),
              ("action", env.action_space, act_shape))
    for what, space, shape in spaces:
        if not isinstance(space, gym.spaces.Box) or space.shape != shape:
            env.close()
            got = f"{type(space).__name__} of shape {getattr(space, 'shape', None)}"
            raise ValueError(f"--env {env_id!r}: its {what} space is a {got}; the dataset's "
                             f"{what}s are Box of shape {shape} (a flat-observation env, e.g. "
                             "mcdpr_gym/MCDPRKinematic-v0)")
    return env


def _net(text: str) -> tuple[int, ...]:
    """``"128,128"`` → ``(128, 128)``; ``ValueError`` naming ``--net``."""
    try:
        return tuple(int(t) for t in text.split(","))
    except ValueError:
        raise ValueError(f"--net {text!r}: expected comma-separated layer widths, e.g. "
                         "128,128") from None


def _share(rate: float) -> str:
    """A success rate in [0, 1] as a percentage; "–" when nothing was measured (NaN)."""
    return "–" if math.isnan(rate) else f"{100 * rate:.0f} %"


def cmd_dagger(args: argparse.Namespace) -> int:
    """DAgger with the planner expert; print the model and the rounds' summary."""
    import json

    with user_input():
        _need_learn_extra()
        from agents.dagger import DAggerConfig, run_dagger, save_dagger

        fields = {"env_id": args.env, "difficulty": args.difficulty, "rounds": args.rounds,
                  "episodes_per_round": args.episodes_per_round, "beta0": args.beta0,
                  "beta_decay": args.beta_decay, "epochs": args.epochs,
                  "batch_size": args.batch_size, "lr": args.lr, "net": _net(args.net),
                  "seed": args.seed, "first_seed": args.first_seed,
                  "eval_episodes": args.eval_episodes,
                  "max_episode_steps": args.max_episode_steps, "planner": args.planner,
                  "drift": args.drift, "resync": args.resync,
                  "plan_iterations": args.plan_iterations, "time_limit": args.time_limit,
                  "init": args.init, "keep_best": not args.keep_last,
                  "lookahead": args.lookahead, "candidates": args.candidates,
                  "clearance": args.clearance, "cable_slack": args.cable_slack,
                  "noise": args.noise, "standardize": args.standardize,
                  "scene_obs": args.scene_obs}
        try:
            cfg = DAggerConfig(**fields)
        except ValueError as exc:  # name the flag, not the field
            msg = str(exc)
            for name in fields:
                if msg.startswith(f"{name} ="):
                    flag = "--" + ("env" if name == "env_id" else name.replace("_", "-"))
                    msg = flag + msg[len(name):]
            raise ValueError(msg) from None
        out = _check_model_out(args.out, "--out", source=args.init)
        if args.init is not None:
            from agents.bc import load_ppo

            load_ppo(args.init, flag="--init")  # a wrong file: exit 2 before any round
        if args.work is None and not out.is_file() and out.exists():
            raise ValueError(f"--out {args.out}: not a regular file, so there is no default "
                             "--work next to it; give --work DIR")
        work = check_writable_dir(args.work or str(Path(args.out).with_suffix("")) + "-work",
                                  "--work")
        from mcdpr_gym.envs import check_env_id

        check_env_id(cfg.env_id)

    def report(row: dict[str, Any]) -> None:
        if not args.quiet:
            print(f"  round {row['round']}: beta {row['beta']:.3f}, +{row['new_rows']} rows "
                  f"({row['rows']} in all, {100 * row['learner_share']:.0f} % learner "
                  f"actions), rollouts {100 * row['rollout_success']:.0f} % success, learner "
                  f"alone {_share(row['eval_success'])}, expert {row['expert_plans']} "
                  f"plans in {row['expert_label_time_s']:.1f} s", flush=True)

    res = run_dagger(cfg, progress=not args.quiet, on_round=report)
    paths = save_dagger(res, out, work)
    last = res.history[-1]
    spent = {k: sum(h[f"expert_{k}"] for h in res.history) for k in
             ("labels", "plans", "failed_plans", "label_time_s")}
    chosen = res.history[res.chosen_round]
    n = cfg.eval_episodes
    alone = (f"learner alone {_share(chosen['eval_success'])} success on {n} evaluation "
             f"scenario{'' if n == 1 else 's'}" if n else "not evaluated: --eval-episodes 0")
    print(f"mcdpr dagger: {cfg.rounds} round{'' if cfg.rounds == 1 else 's'}, {last['rows']} "
          f"labelled states; wrote {paths['model']}, the policy of round {res.chosen_round} "
          f"({alone})")
    print(f"  expert: {spent['labels']} labels, {spent['plans']} plans "
          f"({spent['failed_plans']} failed), {spent['label_time_s']:.1f} s of labelling")
    print(f"  dataset, history and learning curve in {work} "
          f"(sha256 {json.loads(paths['history'].read_text())['dataset_sha256'][:16]})")
    kind = "scene" if cfg.scene_obs else "dagger"
    print(f"  benchmark it with: mcdpr benchmark --agents planner,{kind}={paths['model']} "
          f"--difficulty {cfg.difficulty} --episodes 100 --out DIR")
    return 0


def cmd_benchmark(args: argparse.Namespace) -> int:
    """Planner and policies on the same held-out scenarios: table.md, episodes.csv, plots."""
    from pathlib import Path

    from agents import benchmark as bm
    from mcdpr_gym.cli import UserError
    from mcdpr_gym.execution import JournalInUse
    from mcdpr_gym.io import write_text_atomic

    with user_input():
        seeds = list(_check_episodes(args))
        agents = bm.parse_agents(args.agents, args.inference)
        check_execution_args(args)
        check_difficulty(args.difficulty, "--difficulty")
        if any(a.kind in bm.SB3_KINDS for a in agents):
            _need_learn_extra()
        check_folder_name(args.out, "--out")  # made only once the agents pass their checks
        bm.check_agents(agents, args.env, args.max_episode_steps, args.difficulty)
        out = check_writable_dir(args.out, "--out")
    try:
        rows = bm.run_benchmark(agents, seeds, args.env, progress=not args.quiet,
                                max_steps=args.max_episode_steps, difficulty=args.difficulty,
                                journal=out / "episodes.jsonl", **execution_kwargs(args))
    except JournalInUse as exc:  # raised before any episode: another benchmark on this --out
        raise UserError(str(exc)) from None
    summ = bm.summary(rows)
    level = "paper" if args.difficulty == MAX_DIFFICULTY else f"difficulty-{args.difficulty}"
    footer = (f"{args.env}, {level} scenarios of seeds {seeds[0]}–{seeds[-1]} "
              f"({len(seeds)} per agent), {execution_label(args)}.")
    how = {a.name: bm.inference_used(a) for a in agents}
    if any(how.values()):
        footer += " How each policy acts: " + "; ".join(
            f"{name} by {bm.INFERENCE_LABEL[h]}" for name, h in how.items() if h) + "."
    table = bm.table_markdown(summ, footer)
    write_text_atomic(Path(out) / "episodes.csv", bm.rows_csv(rows))
    write_text_atomic(Path(out) / "table.md", table)
    write_text_atomic(Path(out) / "summary.csv", bm.summary_csv(summ))
    figures = bm.plot(rows, summ, Path(out))
    print(table, end="")
    print(f"\nwrote {out / 'table.md'}, {out / 'summary.csv'}, {out / 'episodes.csv'}, " +
          ", ".join(str(p) for p in figures))
    return 0


def add_commands(sub: Any) -> None:
    """The learning layer's commands."""
    from agents.benchmark import INFERENCE

    p = sub.add_parser("demos", help="roll the planner expert and store a Minari dataset",
                       formatter_class=DefaultsHelpFormatter,
                       description="Roll the planner expert in an env on the paper scenarios of "
                       "seeds S..S+N-1 and store the episodes as a Minari dataset (offline, under "
                       "$MINARI_DATASETS_PATH). Episodes whose planner found no plan are kept "
                       "and flagged (infos['expert_success']). Each finished episode is saved "
                       "in --work at once; the same command run again resumes.")
    p.add_argument("--episodes", type=int, required=True, metavar="N", help="episodes")
    p.add_argument("--out", required=True, metavar="DATASET_ID",
                   help="Minari dataset id, e.g. mcdpr/paper/expert-v0 (must not exist)")
    p.add_argument("--first-seed", type=int, default=0, metavar="S", help="first scenario seed")
    p.add_argument("--env", default="mcdpr_gym/MCDPRKinematic-v0",
                   help="env id (default: the kinematic env; mcdpr_gym/MCDPR-v0 for PyBullet)")
    p.add_argument("--planner", default="adaptive-rrt", help="the expert's planner")
    p.add_argument("--time-limit", type=float, default=60.0, help="planning budget [s]")
    p.add_argument("--difficulty", type=int, default=MAX_DIFFICULTY, metavar="K",
                   help="the scenarios' graded task, 0 (easiest) ... 3 (the paper task, the "
                   "default): mcdpr_gym.scenario.DIFFICULTIES")
    p.add_argument("--work", default=None, metavar="DIR",
                   help="episode files and journal, for resuming (default: "
                   "runs/demos/<DATASET_ID with / as __>)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_execution_args(p)
    p.set_defaults(func=cmd_demos)

    p = sub.add_parser("train", help="train PPO, SAC or SAC+HER (stable-baselines3)",
                       formatter_class=DefaultsHelpFormatter,
                       description="Train an SB3 agent with the hyperparameters of "
                       "agents/hyperparams/ALGO.yml for --env; the run folder "
                       "runs/ENV__ALGO__SEED__TIME gets the model, EvalCallback's best model and "
                       "evaluations, checkpoints and TensorBoard logs.")
    p.add_argument("--algo", required=True, choices=("ppo", "sac", "her"),
                   help="ppo, sac, or her (SAC with HER on a goal-conditioned env)")
    p.add_argument("--env", required=True, help="env id, e.g. mcdpr_gym/MCDPRKinematic-v0")
    p.add_argument("--steps", type=int, required=True, metavar="N", help="env steps")
    p.add_argument("--seed", type=int, default=0, help="seed of the model, the envs and their "
                   "scenarios")
    p.add_argument("--eval-freq", type=int, default=5000, metavar="N",
                   help="env steps between evaluations (0: none)")
    p.add_argument("--eval-episodes", type=int, default=5, metavar="K",
                   help="episodes per evaluation (EvalCallback, on other scenarios than "
                   "training's)")
    p.add_argument("--checkpoint-freq", type=int, default=10000, metavar="N",
                   help="env steps between checkpoints (0: none)")
    p.add_argument("--max-episode-steps", type=int, default=None, metavar="T",
                   help="override the registered time limit")
    p.add_argument("--runs-dir", default="runs", help="where run folders go")
    p.add_argument("--init", default=None, metavar="MODEL.zip",
                   help="start from this SB3 model (e.g. from mcdpr bc)")
    p.add_argument("--hp", action="append", default=[], metavar="KEY=VALUE",
                   help="override a hyperparameter of the YAML (repeatable), e.g. n_steps=64")
    p.add_argument("--num-envs", type=int, default=None, metavar="N",
                   help="envs stepped together: for the kinematic envs one native vector env "
                   "(compiled, no subprocesses; agents/sb3_vec.py), for the others SB3's "
                   "DummyVecEnv (default: the YAML's n_envs in a DummyVecEnv)")
    p.add_argument("--difficulty", type=int, default=None, metavar="K",
                   help="graded task 0 (the target only, the goal 0.5-1 m away) ... 3 (the "
                   "paper task, the default; 0 with --curriculum): mcdpr_gym.scenario."
                   "DIFFICULTIES")
    p.add_argument("--curriculum", type=float, default=None, metavar="RATE",
                   help="start at --difficulty (default 0) and raise the level by one whenever "
                   "the success rate of the last --curriculum-window training episodes "
                   "reaches RATE (0 < RATE <= 1, e.g. 0.8)")
    p.add_argument("--curriculum-window", type=int, default=100, metavar="N",
                   help="finished training episodes the curriculum's success rate is taken "
                   "over, afresh at each level (default 100, SB3's own success window). With "
                   "many envs the short episodes, the successes, end first at a new level: "
                   "take N of at least --num-envs, or the level rises on a lucky start")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("bc", help="behaviour cloning from a Minari dataset into an SB3 policy",
                       formatter_class=DefaultsHelpFormatter,
                       description="Fit the policy of a new PPO or SAC model to the expert "
                       "actions of a Minari dataset (mean squared error); the saved model "
                       "warm-starts 'mcdpr train --init'.")
    p.add_argument("--dataset", required=True, help="Minari dataset id (from mcdpr demos)")
    p.add_argument("--env", default="mcdpr_gym/MCDPRKinematic-v0", help="env id of the policy")
    p.add_argument("--algo", choices=("ppo", "sac"), default="ppo",
                   help="the SB3 model whose policy is fitted (what mcdpr train --init takes)")
    p.add_argument("--epochs", type=int, default=50, help="passes over the dataset")
    p.add_argument("--net", default="64,64",
                   help="hidden layer widths of the policy, comma-separated")
    p.add_argument("--batch-size", type=int, default=64, help="minibatch size")
    p.add_argument("--seed", type=int, default=0, help="seed of the weights and the batches")
    p.add_argument("--out", required=True, metavar="MODEL.zip", help="output model")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_bc)

    p = sub.add_parser(
        "dagger", help="DAgger with the planner expert into an SB3 policy",
        formatter_class=DefaultsHelpFormatter,
        description="DAgger (Ross et al. 2011): each round rolls the learner out with the "
        "beta-mixture (the expert's action with probability beta0 * beta_decay^round, the "
        "learner's otherwise; round 0 with beta0 = 1 is the expert alone), labels every visited "
        "state with the planner expert's action at that state, adds the rows to the dataset and "
        "trains the policy further on all of it (behaviour cloning, agents/bc.py). The expert "
        "at a learner's state: the tracker's action on the current plan while the tracking "
        "error is <= --resync; re-timed onto the nearest plan sample while that is <= --drift; "
        "else a new plan from the learner's state. Training scenarios are the level's seeds "
        "from --first-seed (evaluation: --first-seed + 50000 on), all below the benchmark's "
        "held-out seeds (100000 on). Writes the model (an SB3 PPO zip, as mcdpr bc's: mcdpr "
        "benchmark --agents dagger=ZIP) and, in --work, dataset.npz, history.json and "
        "learning_curve.png.")
    p.add_argument("--env", default="mcdpr_gym/MCDPRKinematic-v0", help="env id")
    p.add_argument("--difficulty", type=int, default=0, metavar="K",
                   help="graded task 0 (easiest) ... 3 (the paper task)")
    p.add_argument("--rounds", type=int, default=10, metavar="N", help="DAgger rounds")
    p.add_argument("--episodes-per-round", type=int, default=20, metavar="E",
                   help="rollouts per round")
    p.add_argument("--beta0", type=float, default=1.0, help="round 0's expert share")
    p.add_argument("--beta-decay", type=float, default=0.5,
                   help="the expert share's factor per round")
    p.add_argument("--epochs", type=int, default=10,
                   help="BC epochs over the whole dataset after each round")
    p.add_argument("--batch-size", type=int, default=256, help="BC minibatch size")
    p.add_argument("--lr", type=float, default=1e-3, help="Adam's learning rate")
    p.add_argument("--net", default="128,128", help="hidden layer widths of the policy")
    p.add_argument("--seed", type=int, default=0,
                   help="mixture draws, plan seeds, weights and batches")
    p.add_argument("--first-seed", type=int, default=0, metavar="S",
                   help="first training scenario seed")
    p.add_argument("--eval-episodes", type=int, default=10, metavar="K",
                   help="learner-only episodes after each round (0: none)")
    p.add_argument("--max-episode-steps", type=int, default=None, metavar="T",
                   help="override the registered time limit")
    p.add_argument("--planner", default="adaptive-rrt", help="the expert's planner")
    p.add_argument("--drift", type=float, default=0.15,
                   help="distance to the plan [m] beyond which the expert re-plans")
    p.add_argument("--resync", type=float, default=0.05,
                   help="tracking error [m] beyond which the expert re-times onto the plan")
    p.add_argument("--plan-iterations", type=int, default=20000,
                   help="the planner's work budget per plan (RRT iterations)")
    p.add_argument("--time-limit", type=float, default=10.0,
                   help="planning time limit per plan [s] (a safety net; plans that reach it "
                   "depend on the machine's load)")
    p.add_argument("--init", default=None, metavar="MODEL.zip",
                   help="a PPO zip (e.g. from mcdpr bc) as round 0's learner")
    p.add_argument("--keep-last", action="store_true",
                   help="write the last round's policy (default: the round whose learner did "
                   "best alone on the --eval-episodes scenarios, the later on ties)")
    p.add_argument("--lookahead", type=float, default=0.0, metavar="S",
                   help="the expert tracks its plan this far [s] ahead of the plan's clock "
                   "(with a small --resync: a path follower, a function of the state)")
    p.add_argument("--candidates", type=int, default=1, metavar="K",
                   help="plans per expert search; it keeps the shortest (fewer route modes)")
    p.add_argument("--clearance", type=float, default=None, metavar="M",
                   help="the expert's plans keep the bases this far beyond eq. 2, 3 [m] "
                   "(default: the preset's)")
    p.add_argument("--cable-slack", type=float, default=None, metavar="M",
                   help="the expert's plans keep this much of eq. 5, 6 at waypoints [m] "
                   "(default: the planner's 0.03)")
    p.add_argument("--noise", type=float, default=0.0, metavar="SIGMA",
                   help="DART: Gaussian noise of this std on the expert's executed actions "
                   "(labels stay clean)")
    p.add_argument("--standardize", action="store_true",
                   help="the policy standardises its input (round 0's mean and std)")
    p.add_argument("--scene-obs", action="store_true",
                   help="the policy sees every obstacle: the env's observation plus the scene "
                   "block of agents.scene (benchmark it as scene=MODEL.zip)")
    p.add_argument("--out", required=True, metavar="MODEL.zip", help="output model")
    p.add_argument("--work", default=None, metavar="DIR",
                   help="dataset, history and learning curve (default: OUT without .zip + "
                   "'-work')")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no per-round lines")
    p.set_defaults(func=cmd_dagger)

    p = sub.add_parser("benchmark", help="planner vs policies on the same held-out scenarios",
                       formatter_class=DefaultsHelpFormatter,
                       description="Run every agent on the paper scenarios of seeds S..S+N-1 in "
                       "the env and write DIR/table.md, DIR/episodes.csv and two plots (success "
                       "vs compute, per-scenario outcomes). Agents: planner[=NAME], random, zero, "
                       "ppo=ZIP, sac=ZIP, bc=ZIP, her=ZIP (her runs on the goal-conditioned twin "
                       "of the env), dagger=ZIP, scene=ZIP (a policy of mcdpr dagger "
                       "--scene-obs), mdn=FILE.pt (a mixture-density policy, agents/mdn.py).")
    p.add_argument("--agents", required=True, metavar="A,B,...", help="agents, comma-separated")
    p.add_argument("--episodes", type=int, required=True, metavar="N", help="scenarios")
    p.add_argument("--first-seed", type=int, default=100000, metavar="S",
                   help="first scenario seed (default: 100000, never used for demos or "
                   "training)")
    p.add_argument("--env", default="mcdpr_gym/MCDPRKinematic-v0", help="env id")
    p.add_argument("--max-episode-steps", type=int, default=None, metavar="T",
                   help="override the registered time limit")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder (its "
                   "episodes.jsonl records finished episodes: the same command resumes)")
    p.add_argument("--difficulty", type=int, default=MAX_DIFFICULTY, metavar="K",
                   help="the scenarios' graded task, 0 (easiest) ... 3 (the paper task, the "
                   "default): mcdpr_gym.scenario.DIFFICULTIES")
    p.add_argument("--inference", choices=INFERENCE, default="lean",
                   help="how the SB3 models act: 'lean' (default), their weights as NumPy "
                   "matrix products where the policy is a plain MLP (the same actions as "
                   "SB3's predict to float32 rounding, without its 0.1–0.5 ms of overhead a "
                   "call; agents.inference), or 'sb3', SB3's predict for every model")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_execution_args(p)
    p.set_defaults(func=cmd_benchmark)
