"""mcdpr replay: a plan tracked in the environment, with tracking errors and a video."""

from __future__ import annotations

import json

import pytest

from mcdpr_gym.cli import main
from mcdpr_gym.plan import read_plan
from mcdpr_gym.scenario import Scenario, scenario_from_seed
from planners.collaborative import plan_scenario
from planners.replay import replay_plan


@pytest.fixture(scope="module")
def plan_file(tmp_path_factory):
    plan = plan_scenario(scenario_from_seed(2), seed=0, time_limit=20.0)
    assert plan.success
    path = tmp_path_factory.mktemp("replay") / "plan.json"
    plan.write(path)
    return path


def test_kinematic_replay_tracks_the_plan_to_the_goal(plan_file, tmp_path):
    res = replay_plan(read_plan(plan_file), backend="kinematic", video=tmp_path / "r.gif",
                      every=10, width=64, height=48, progress=False)
    assert res.termination == "success"
    assert res.summary()["base_max"] < 0.02 and res.summary()["ee_max"] < 0.02
    assert (tmp_path / "r.gif").stat().st_size > 0 and res.frames > 10


def test_replay_cli_prints_errors_and_refuses_bad_input(plan_file, tmp_path, capsys):
    assert main(["replay", str(plan_file), "--backend", "kinematic", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "tracking error, bases" in out and "paper, CoppeliaSim: max 2.8 cm" in out
    assert main(["replay", str(tmp_path / "missing.json")]) == 2
    assert main(["replay", str(plan_file), "--video", str(tmp_path / "v.avi")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(line.startswith("mcdpr replay: error:") for line in err)
    assert ".gif or .mp4" in err[1] and not list(tmp_path.glob("*.avi*"))


@pytest.mark.parametrize("flags", [("--width", "-5"), ("--width", "0"), ("--height", "100000")])
def test_replay_cli_refuses_a_bad_frame_size(plan_file, tmp_path, capsys, flags):
    """A negative, zero or huge video size is bad input (it was a traceback from the renderer
    or from allocating a 28 GiB frame), refused before any replay."""
    video = tmp_path / "v.gif"
    assert main(["replay", str(plan_file), "--backend", "kinematic", "--quiet", "--video",
                 str(video), *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"mcdpr replay: error: {flags[0]} = {flags[1]}")
    assert not video.exists()
    with pytest.raises(ValueError, match=flags[0].lstrip("-")):
        replay_plan(read_plan(plan_file), backend="kinematic",
                    **{flags[0].lstrip("-"): int(flags[1])})


@pytest.mark.parametrize("verify", [True, False])
def test_a_successful_plan_without_a_trajectory_is_bad_input(plan_file, tmp_path, capsys,
                                                             verify):
    """success = true with an empty trajectory (a doctored or truncated file) was a traceback
    from the tracker (exit 1), with or without --no-verify."""
    doc = json.loads(plan_file.read_text())
    doc["trajectory"] = {k: [] for k in doc["trajectory"]}
    bad = tmp_path / "empty.json"
    bad.write_text(json.dumps(doc))
    flags = [] if verify else ["--no-verify"]
    assert main(["replay", str(bad), "--backend", "kinematic", "--quiet", *flags]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "empty.json: trajectory: 0 sample(s)" in err[0], err


def test_a_plan_with_a_free_end_effector_goal_reaches_it_in_replay():
    """ee_goal null: the env took the goal formation's centre at the start height as the goal,
    which the plan never meant to reach, and the replay ended in its time limit."""
    doc = scenario_from_seed(2).to_dict()
    doc["ee_goal"] = None
    plan = plan_scenario(Scenario.from_dict(doc), seed=0, time_limit=20.0)
    assert plan.success, plan.message
    res = replay_plan(plan, backend="kinematic", progress=False)
    assert res.termination == "success", res.summary()


def test_an_mp4_without_its_writer_is_refused_before_the_replay(plan_file, tmp_path, capsys):
    """Without imageio-ffmpeg the whole replay ran, then its frames met an ImportError."""
    import importlib.util

    if importlib.util.find_spec("imageio_ffmpeg") is not None:
        pytest.skip("imageio-ffmpeg is installed: .mp4 can be written")
    video = tmp_path / "v.mp4"
    assert main(["replay", str(plan_file), "--backend", "kinematic", "--quiet", "--video",
                 str(video)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "imageio-ffmpeg is not installed" in err[0], err
    assert not list(tmp_path.iterdir())


def test_a_failed_plan_is_refused(tmp_path):
    plan = plan_scenario(scenario_from_seed(0), seed=0, time_limit=1e-3)
    assert not plan.success
    with pytest.raises(ValueError, match="not a successful plan"):
        replay_plan(plan)


@pytest.mark.slow
def test_pybullet_replay_reaches_the_goal(plan_file):
    res = replay_plan(read_plan(plan_file), progress=False)
    assert res.termination == "success", res.summary()
