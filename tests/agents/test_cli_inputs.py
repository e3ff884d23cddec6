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
