"""``mcdpr train --difficulty`` and ``--curriculum`` (issue 16, item 2)."""

from __future__ import annotations

from types import SimpleNamespace

import pytest

pytest.importorskip("stable_baselines3")

import yaml

from agents.train import Curriculum, TrainConfig, curriculum_callback
from mcdpr_gym.cli import main

KINEMATIC = "mcdpr_gym/MCDPRKinematic-v0"


def test_curriculum_raises_the_level_at_the_threshold_over_a_full_window() -> None:
    c = Curriculum(level=0, threshold=0.75, window=4)
    assert [c.record(s) for s in (True, True, True)] == [None, None, None]  # window not full
    assert c.record(False) == 1  # 3 of 4 = 0.75
    assert [c.record(s) for s in (True, False, True, False)] == [None] * 4  # 2 of 4
    assert [c.record(True) for _ in range(2)] == [None, 2]  # T F T T: 3 of the last 4
    c.level = 3
    assert all(c.record(True) is None for _ in range(8))  # the paper task is the last level


class _FakeVecEnv:
    def __init__(self) -> None:
        self.calls: list[tuple[str, int]] = []

    def env_method(self, name: str, level: int) -> list[None]:
        self.calls.append((name, level))
        return [None]


def test_the_callback_sets_the_level_of_every_env() -> None:
    envs = [_FakeVecEnv(), _FakeVecEnv()]
    cb = curriculum_callback(Curriculum(0, 1.0, window=2), envs)

    class _Logger:
        def record(self, key: str, value: int) -> None:
            pass

    cb.model = SimpleNamespace(logger=_Logger())  # BaseCallback.logger is the model's
    cb.locals = {"dones": [True, False, True], "infos": [{"is_success": True}, {},
                                                           {"is_success": True}]}
    cb._on_step()
    assert envs[0].calls == envs[1].calls == [("set_difficulty", 1)]


@pytest.mark.parametrize("num_envs", [None, 4])
def test_train_with_a_curriculum_sets_the_envs_level(tmp_path, monkeypatch, num_envs) -> None:
    """Through train(): every finished episode counts as a success (record patched), so the
    level climbs to 3 on the training and the evaluation envs, single (DummyVecEnv) and native
    vector envs alike."""
    from agents import train as tr
    from mcdpr_gym.envs.mcdpr_v0 import MCDPREnv
    from mcdpr_gym.envs.vector import MCDPRVectorEnv

    seen: list[tuple[str, int]] = []
    for cls in (MCDPREnv, MCDPRVectorEnv):
        original = cls.set_difficulty

        def spy(self, level, _original=original, _name=cls.__name__):
            seen.append((_name, level))
            return _original(self, level)

        monkeypatch.setattr(cls, "set_difficulty", spy)
    real_record = tr.Curriculum.record
    monkeypatch.setattr(tr.Curriculum, "record", lambda self, success: real_record(self, True))
    cfg = TrainConfig(algo="ppo", env_id=KINEMATIC, steps=64, eval_freq=0, checkpoint_freq=0,
                      max_episode_steps=4, runs_dir=str(tmp_path), progress_bar=False,
                      overrides={"n_steps": 16, "batch_size": 16, "n_envs": 2},
                      num_envs=num_envs, curriculum=0.5, curriculum_window=1)
    out = tr.train(cfg)
    hp = yaml.safe_load((out / "hyperparams.yml").read_text())
    assert hp["difficulty"] == 0 and hp["curriculum"] == 0.5
    name = "MCDPRVectorEnv" if num_envs else "MCDPREnv"
    assert {lv for n, lv in seen if n == name} == {1, 2, 3}
    # the training envs (2 or 4, or one vector env) and the evaluation env were all told
    calls_at_1 = sum(1 for n, lv in seen if lv == 1)
    assert calls_at_1 >= (2 if num_envs else 3)


def test_mcdpr_train_difficulty_runs(tmp_path) -> None:
    args = ["train", "--algo", "ppo", "--env", KINEMATIC, "--steps", "32", "--eval-freq", "0",
            "--checkpoint-freq", "0", "--max-episode-steps", "8", "--runs-dir", str(tmp_path),
            "--hp", "n_steps=16", "--hp", "batch_size=16", "--hp", "n_envs=2",
            "--difficulty", "1", "--curriculum", "0.5", "--curriculum-window", "300", "--quiet"]
    assert main(args) == 0
    (run,) = tmp_path.iterdir()
    hp = yaml.safe_load((run / "hyperparams.yml").read_text())
    assert (hp["difficulty"], hp["curriculum"], hp["curriculum_window"]) == (1, 0.5, 300)


@pytest.mark.parametrize(("option", "value"), [("--difficulty", "4"), ("--difficulty", "-1"),
                                               ("--curriculum", "0"), ("--curriculum", "1.5"),
                                               ("--curriculum-window", "0")])
def test_mcdpr_train_refuses_bad_levels_and_rates(capsys, tmp_path, option, value) -> None:
    assert main(["train", "--algo", "ppo", "--env", KINEMATIC, "--steps", "64",
                 "--runs-dir", str(tmp_path), option, value]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and option in err[0], err
    assert not list(tmp_path.iterdir())
