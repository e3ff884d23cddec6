"""Learning baselines on tiny budgets: demos round-trip through Minari, behaviour cloning,
and `mcdpr train` for each algorithm."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
minari = pytest.importorskip("minari")

import gymnasium as gym  # noqa: E402

from agents.bc import load_demos, save_bc, train_bc  # noqa: E402
from agents.demos import collect_demos  # noqa: E402
from mcdpr_gym.cli import main  # noqa: E402

KINEMATIC = "mcdpr_gym/MCDPRKinematic-v0"


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    import os

    os.environ["MINARI_DATASETS_PATH"] = str(tmp_path_factory.mktemp("minari"))
    stats = collect_demos("mcdpr/test/expert-v0", [2, 8], progress=False,
                          work_dir=tmp_path_factory.mktemp("demo-work"))
    return stats


def test_demos_round_trip_through_minari(dataset):
    assert dataset.episodes == 2 and dataset.expert_successes == 2 and dataset.goal_reached == 2
    ds = minari.load_dataset(dataset.dataset_id)
    assert ds.total_episodes == 2 and ds.total_steps == dataset.steps
    env = gym.make(KINEMATIC)
    first = next(iter(ds.iterate_episodes()))
    obs, _ = env.reset(seed=2, options={"scenario_seed": 2})
    np.testing.assert_array_equal(first.observations[0], obs)  # the stored start is the env's
    assert first.infos["scenario_seed"][0] == 2 and first.infos["expert_success"].all()
    assert first.terminations[-1] and ds.spec.env_spec.id == KINEMATIC
    with pytest.raises(ValueError, match="already exists"):
        collect_demos(dataset.dataset_id, [3], progress=False)


def test_behaviour_cloning_fits_the_expert_and_warm_starts_ppo(dataset, tmp_path):
    obs, actions = load_demos(dataset.dataset_id)
    env = gym.make(KINEMATIC)
    res = train_bc(obs, actions, env, algo="ppo", epochs=40, seed=0)
    assert res.losses[-1] < 0.5 * res.losses[0]
    pred, _ = res.model.predict(obs, deterministic=True)
    baseline = np.mean((actions - actions.mean(axis=0)) ** 2)  # predicting the mean action
    assert np.mean((pred - actions) ** 2) < 0.3 * baseline
    path = save_bc(res, tmp_path / "bc")
    from stable_baselines3 import PPO

    again = PPO.load(path, env=env, device="cpu")
    np.testing.assert_allclose(again.predict(obs[:50], deterministic=True)[0], pred[:50],
                               atol=1e-6)


@pytest.mark.parametrize("algo,env_id", [("ppo", KINEMATIC), ("sac", KINEMATIC),
                                         ("her", "mcdpr_gym/MCDPRGoalKinematic-v0")])
def test_mcdpr_train_runs_64_steps(algo, env_id, tmp_path):
    args = ["train", "--algo", algo, "--env", env_id, "--steps", "64", "--eval-freq", "32",
            "--eval-episodes", "1", "--checkpoint-freq", "32", "--max-episode-steps", "16",
            "--runs-dir", str(tmp_path), "--quiet", "--hp", "n_envs=1"]
    if algo == "ppo":
        args += ["--hp", "n_steps=32", "--hp", "batch_size=32"]
    else:
        args += ["--hp", "learning_starts=32", "--hp", "buffer_size=1000"]
    assert main(args) == 0
    (run,) = tmp_path.iterdir()
    for name in ("model.zip", "best_model.zip", "evaluations.npz", "hyperparams.yml"):
        assert (run / name).exists(), name
    assert list((run / "checkpoints").iterdir()) and list((run / "tb").iterdir())


def test_train_refuses_bad_input(capsys):
    assert main(["train", "--algo", "ppo", "--env", "nope-v0", "--steps", "64"]) == 2
    assert "no ppo hyperparameters" in capsys.readouterr().err
    assert main(["train", "--algo", "ppo", "--env", KINEMATIC, "--steps", "0"]) == 2


def test_benchmark_writes_table_csv_and_plots(dataset, tmp_path, capsys):
    obs, actions = load_demos(dataset.dataset_id)
    model = save_bc(train_bc(obs, actions, gym.make(KINEMATIC), epochs=2), tmp_path / "bc")
    out = tmp_path / "bench"
    # (the planner agent is the env's expert, tested in tests/planners/test_expert.py)
    assert main(["benchmark", "--agents", f"zero,random,bc={model}", "--episodes", "1",
                 "--first-seed", "2", "--max-episode-steps", "40", "--out", str(out),
                 "--quiet"]) == 0
    table = (out / "table.md").read_text()
    for name in ("zero", "random", "bc"):
        assert f"| {name} | 1 |" in table
    rows = (out / "episodes.csv").read_text().splitlines()
    assert len(rows) == 4 and rows[0].startswith("agent,seed,termination")
    assert (out / "success_vs_compute.png").stat().st_size > 0
    assert (out / "per_scenario.png").stat().st_size > 0
    assert main(["benchmark", "--agents", "ppo=missing.zip", "--episodes", "1",
                 "--out", str(out)]) == 2
    assert "no model file" in capsys.readouterr().err


def test_demos_do_not_depend_on_workers_and_resume_from_the_work_folder(dataset, tmp_path):
    work = tmp_path / "work"
    again = collect_demos("mcdpr/test/expert-v1", [2, 8], progress=False, work_dir=work, jobs=2)
    assert (again.episodes, again.steps, again.errors) == (2, dataset.steps, {})
    first, second = (list(minari.load_dataset(d).iterate_episodes())
                     for d in (dataset.dataset_id, again.dataset_id))
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a.observations, b.observations)
        np.testing.assert_array_equal(a.actions, b.actions)
    files = sorted(p.name.split("-")[0] for p in (work / "episodes").iterdir())
    assert files == ["2", "8"] and len((work / "demos.jsonl").read_text().splitlines()) == 2
    import agents.demos as demos_module

    real = demos_module.run_demo
    demos_module.run_demo = lambda task: pytest.fail(f"seed {task.seed} planned again")
    try:  # every seed is recorded: the dataset is rebuilt from the episode files alone
        resumed = collect_demos("mcdpr/test/expert-v2", [2, 8], progress=False, work_dir=work)
    finally:
        demos_module.run_demo = real
    assert resumed.steps == dataset.steps
