"""The learning commands' bad inputs (a missing dataset or model file, a file that is not a
model) are exit 2 with one line naming it, before any work; and model files are written
atomically."""

from __future__ import annotations

from pathlib import Path

import pytest
from test_cli_journal import _mcdpr, _one_line_exit_2

pytest.importorskip("stable_baselines3", reason="the learn extra is not installed")


def test_bc_with_a_missing_dataset_is_exit_2(tmp_path, monkeypatch):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    line = _one_line_exit_2(_mcdpr("bc", "--dataset", "nope/none-v0", "--out",
                                   str(tmp_path / "bc.zip")))
    assert "nope/none-v0" in line and "no such Minari dataset" in line
    assert not (tmp_path / "bc.zip").exists()


def test_train_with_a_missing_init_model_is_exit_2_before_any_run(tmp_path):
    line = _one_line_exit_2(_mcdpr("train", "--algo", "ppo", "--env",
                                   "mcdpr_gym/MCDPRKinematic-v0", "--steps", "10", "--init",
                                   str(tmp_path / "none.zip"), "--runs-dir",
                                   str(tmp_path / "runs")))
    assert "--init" in line and "none.zip" in line
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("kind", ["bc", "mdn"])
def test_benchmark_with_a_file_that_is_not_a_model_is_exit_2_before_any_episode(tmp_path,
                                                                                  kind):
    bad = tmp_path / "model.json"
    bad.write_text("{}", encoding="utf-8")
    out = tmp_path / "bench"
    line = _one_line_exit_2(_mcdpr("benchmark", "--agents", f"zero,{kind}={bad}",
                                   "--episodes", "1", "--max-episode-steps", "5", "--jobs", "1",
                                   "--quiet", "--out", str(out)))
    assert str(bad) in line
    assert not (out / "episodes.jsonl").exists() and not (out / "table.md").exists()


class _CrashingModel:
    """Writes half a file, then fails (a Ctrl-C or a full disk during SB3's save)."""

    def save(self, f) -> None:
        f.write(b"PK half a zip")
        raise KeyboardInterrupt


def test_a_crash_while_saving_a_model_leaves_the_old_file(tmp_path):
    from agents.bc import save_sb3

    old = tmp_path / "model.zip"
    old.write_bytes(b"the old model")
    with pytest.raises(KeyboardInterrupt):
        save_sb3(_CrashingModel(), old)
    assert old.read_bytes() == b"the old model"
    assert [p.name for p in tmp_path.iterdir()] == ["model.zip"]  # no temporary left


def test_a_saved_bc_model_loads_and_gets_its_zip_suffix(tmp_path):
    import gymnasium as gym
    from stable_baselines3 import PPO

    import mcdpr_gym  # noqa: F401
    from agents.bc import save_sb3

    env = gym.make("mcdpr_gym/MCDPRKinematic-v0")
    model = PPO("MlpPolicy", env, n_steps=8, batch_size=8, device="cpu", seed=0)
    path = save_sb3(model, tmp_path / "m")
    assert path == tmp_path / "m.zip" and Path(path).is_file()
    again = PPO.load(path, device="cpu")
    obs, _ = env.reset(seed=0)
    assert again.predict(obs, deterministic=True)[0].shape == (11,)


# -- found by a new-user trial (2026-12-21): each case failed before its fix ------------------

PPO_TRAIN = ("train", "--algo", "ppo", "--env", "mcdpr_gym/MCDPRKinematic-v0", "--steps", "10",
             "--eval-freq", "0", "--checkpoint-freq", "0", "--quiet")


@pytest.mark.parametrize("extra,needle", [
    (("--hp", "foo=3"), "--hp foo: not a PPO hyperparameter"),
    (("--hp", "n_steps=abc"), "--hp n_steps='abc'"),
    (("--hp", "learning_rate=nan"), "--hp learning_rate='nan'"),
    (("--hp", "policy=Foo"), "--hp policy='Foo'"),
    (("--init", "README.md"), "--init README.md: SB3 cannot train it as a PPO model"),
    (("--init", "checkpoints/sac.zip"), "--init checkpoints/sac.zip: SB3 cannot train it"),
    (("--max-episode-steps", "0"), "--max-episode-steps = 0"),
])
def test_train_refuses_bad_settings_before_any_run_folder(tmp_path, extra, needle):
    runs = tmp_path / "runs"
    line = _one_line_exit_2(_mcdpr(*PPO_TRAIN, "--runs-dir", str(runs), *extra))
    assert needle in line
    assert not runs.exists()


def test_train_init_applies_the_hyperparameters_and_records_the_network(tmp_path):
    import yaml
    from stable_baselines3 import PPO

    r = _mcdpr("train", "--algo", "ppo", "--env", "mcdpr_gym/MCDPRKinematic-v0", "--steps", "32",
               "--num-envs", "2", "--hp", "n_steps=16", "--hp", "batch_size=16",
               "--eval-freq", "0", "--checkpoint-freq", "0", "--quiet", "--init",
               "checkpoints/bc.zip", "--runs-dir", str(tmp_path))
    assert r.returncode == 0, r.stderr
    (run,) = tmp_path.iterdir()
    model = PPO.load(run / "model.zip", device="cpu")
    assert (model.n_steps, model.batch_size) == (16, 16)  # SB3's defaults were 2048, 64
    hp = yaml.safe_load((run / "hyperparams.yml").read_text())
    assert (hp["n_steps"], hp["batch_size"], hp["init"]) == (16, 16, "checkpoints/bc.zip")
    assert hp["policy_kwargs"] == model.policy_kwargs  # the network of --init, not the YAML's


@pytest.mark.parametrize("extra,needle", [
    (("--agents", "planner", "--env", "nope"), "--env 'nope': not a registered env id"),
    (("--agents", "planner=nope"), "--agents planner=nope: expert 'nope': unknown"),
    (("--agents", "zero", "--max-episode-steps", "0"), "--max-episode-steps = 0"),
    (("--agents", "ppo=checkpoints/sampler_flow.pt"), "not a PPO or SAC model file"),
    (("--agents", "random", "--first-seed", str(2**64 - 1), "--episodes", "2"),
     "would pass 2^64 - 1"),
])
def test_benchmark_refuses_bad_settings_before_any_episode_or_folder(tmp_path, extra, needle):
    out = tmp_path / "bench"
    args = ("benchmark", *extra) + (() if "--episodes" in extra else ("--episodes", "1"))
    line = _one_line_exit_2(_mcdpr(*args, "--quiet", "--out", str(out)))
    assert needle in line
    assert not out.exists()


DAGGER = ("dagger", "--difficulty", "0", "--rounds", "1", "--episodes-per-round", "1",
          "--eval-episodes", "0", "--epochs", "1", "--max-episode-steps", "20", "--quiet")


def test_dagger_refuses_to_overwrite_its_init_model(tmp_path):
    init = tmp_path / "init.zip"
    init.write_bytes(Path("checkpoints/dagger_level0.zip").read_bytes())
    for out in (init, tmp_path / "init"):  # ".zip" is added to the second
        line = _one_line_exit_2(_mcdpr(*DAGGER, "--init", str(init), "--out", str(out)))
        assert "is the input file" in line
    assert init.read_bytes() == Path("checkpoints/dagger_level0.zip").read_bytes()


@pytest.mark.parametrize("case", ["folder", "dangling", "device", "not-a-model"])
def test_dagger_checks_the_file_it_writes_before_any_round(tmp_path, case):
    args: tuple[str, ...] = ("--out", str(tmp_path / "m"))
    if case == "folder":
        (tmp_path / "m.zip").mkdir()  # --out m writes m.zip
    elif case == "dangling":
        (tmp_path / "m.zip").symlink_to(tmp_path / "missing.zip")
    elif case == "device":
        args = ("--out", "/dev/null")  # written in place; no default --work next to it
    else:
        args += ("--init", "README.md")
    line = _one_line_exit_2(_mcdpr(*DAGGER, *args))
    assert ("--init" if case == "not-a-model" else "--out") in line
    assert not (tmp_path / "m-work").exists() and not Path("/dev/null-work").exists()


def test_bc_checks_out_and_env_before_training(tmp_path, monkeypatch):
    """``--out`` as a folder, a name ending in '/' or a dangling link, and an ``--env`` the
    dataset does not fit, are refused before the dataset is even read; ``/dev/null`` is
    written in place, not next to it."""
    from agents.bc import model_path

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    (tmp_path / "adir").mkdir()
    (tmp_path / "dangl.zip").symlink_to(tmp_path / "missing.zip")
    for out, needle in ((tmp_path / "adir", "is a folder"), (f"{tmp_path}/new/", "ends with '/'"),
                        (tmp_path / "dangl.zip", "symbolic link to a missing file")):
        line = _one_line_exit_2(_mcdpr("bc", "--dataset", "nope/none-v0", "--out", str(out)))
        assert needle in line and "--out" in line
    assert model_path("/dev/null") == Path("/dev/null")
    assert model_path(tmp_path / "m") == tmp_path / "m.zip"


def test_bc_refuses_an_env_the_dataset_does_not_fit():
    from agents.cli import _check_env_for

    with pytest.raises(ValueError, match="--env 'CartPole-v1': its observation space"):
        _check_env_for("CartPole-v1", (75,), (11,))
    with pytest.raises(ValueError, match="Dict; expected a flat"):
        _check_env_for("mcdpr_gym/MCDPRGoalKinematic-v0", (75,), (11,))
    with pytest.raises(ValueError, match="not a registered env id"):
        _check_env_for("nope", (75,), (11,))


@pytest.mark.parametrize("extra,needle", [
    (("--out", "mcdpr/t/expert-vX"), "expected a Minari dataset id namespace/name-vN"),
    (("--out", "../../e-v1"), "expected a Minari dataset id"),
    (("--out", "mcdpr/t/n-v1", "--env", "mcdpr_gym/MCDPRGoalKinematic-v0"), "Dict"),
    (("--out", "mcdpr/t/n-v1", "--planner", "nope"), "--planner 'nope': unknown"),
    (("--out", "mcdpr/t/n-v1", "--time-limit", "0"), "--time-limit = 0.0"),
    (("--out", "mcdpr/t/n-v1", "--time-limit", "nan"), "--time-limit = nan"),
])
def test_demos_refuses_bad_settings_before_any_episode(tmp_path, monkeypatch, extra, needle):
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    work = tmp_path / "work"
    line = _one_line_exit_2(_mcdpr("demos", "--episodes", "1", "--difficulty", "0", "--jobs",
                                   "1", "--work", str(work), *extra))
    assert needle in line
    assert not work.exists()


def test_a_failed_dataset_write_leaves_no_broken_dataset(tmp_path, monkeypatch):
    """Minari's writer failing half-way (a bad id did, before the id was checked first) must
    not leave a dataset folder: a broken one makes every later ``list_local_datasets`` fail."""
    import minari

    from agents import demos

    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "datasets"))
    folder = demos.check_new_dataset("mcdpr/t/x-v0", "--out")

    def half_written(**kwargs) -> None:
        (folder / "data").mkdir(parents=True)
        raise TypeError("the writer failed")

    monkeypatch.setattr(minari, "create_dataset_from_buffers", half_written)
    monkeypatch.setattr(demos, "run_journaled", lambda *a, **k: [
        {"seed": 0, "expert_success": True, "reached": True, "steps": 1, "error": ""}])
    monkeypatch.setattr(demos, "load_episode", lambda path, seed: None)
    with pytest.raises(TypeError, match="the writer failed"):
        demos.collect_demos("mcdpr/t/x-v0", [0], work_dir=tmp_path / "w", progress=False)
    assert not folder.exists()
    assert minari.list_local_datasets() == {}


def test_the_same_model_saves_to_the_same_bytes_in_two_processes(tmp_path):
    """SB3's zip had wall-clock time stamps and object addresses (``<function … at 0x…>``) in
    its ``data`` entry, so two runs of the same seed gave different files (a trial found it);
    :func:`agents.bc.save_sb3` writes them reproducibly, and the file still loads."""
    import subprocess
    import sys
    import time

    from stable_baselines3 import PPO

    code = ("import sys, gymnasium as gym, mcdpr_gym; from stable_baselines3 import PPO; "
            "from agents.bc import save_sb3; "
            "m = PPO('MlpPolicy', gym.make('mcdpr_gym/MCDPRKinematic-v0'), seed=0, "
            "device='cpu'); save_sb3(m, sys.argv[1])")
    paths = [tmp_path / "a.zip", tmp_path / "b.zip"]
    for path in paths:
        subprocess.run([sys.executable, "-c", code, str(path)], check=True,
                       cwd=Path(__file__).resolve().parents[2])
        time.sleep(2.1)  # a zip time stamp's resolution is 2 s
    assert paths[0].read_bytes() == paths[1].read_bytes()
    model = PPO.load(paths[0], device="cpu")
    assert model.lr_schedule(1.0) == pytest.approx(3e-4)


def test_a_failed_write_leaves_a_dataset_that_was_there_before(tmp_path):
    """Another run's dataset that appeared while this one collected its episodes is not this
    run's to remove (a reviewer's case: Minari then refuses the id, and the old cleanup would
    have deleted the other run's finished dataset)."""
    from agents.demos import _removed_on_error

    theirs = tmp_path / "theirs"
    (theirs / "data").mkdir(parents=True)
    with pytest.raises(FileExistsError), _removed_on_error(theirs):
        raise FileExistsError("already exists")
    assert (theirs / "data").is_dir()
    mine = tmp_path / "mine"
    with pytest.raises(TypeError), _removed_on_error(mine):
        (mine / "data").mkdir(parents=True)
        raise TypeError("half written")
    assert not mine.exists()


@pytest.mark.parametrize("args,needle", [
    (PPO_TRAIN + ("--init", "checkpoints/bc.zip", "--hp", "policy_kwargs={net_arch: [8]}"),
     "--hp policy_kwargs: with --init the network is the initial model's"),
    (PPO_TRAIN + ("--seed", str(2**32)), "--seed = 4294967296: expected at most 2^32 - 1"),
    (("bc", "--dataset", "nope/none-v0", "--seed", str(2**32), "--out", "m.zip"),
     "--seed = 4294967296"),
    (DAGGER + ("--seed", str(2**32), "--out", "m.zip"), "--seed = 4294967296"),
])
def test_seeds_sb3_cannot_take_and_network_settings_with_init_are_refused(tmp_path, args,
                                                                          needle):
    line = _one_line_exit_2(_mcdpr(*args, "--runs-dir", str(tmp_path / "runs"))
                            if args[0] == "train" else _mcdpr(*args))
    assert needle in line
    assert not (tmp_path / "runs").exists()
