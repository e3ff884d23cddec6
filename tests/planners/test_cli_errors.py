"""Which errors are the user's (issue 18 items 10, 11, 17, 19): only a ``UserError`` is exit 2
with one line; a ``ValueError`` from inside the work is a bug and shows as one. In-process
``mcdpr`` calls, none of which plans."""

from __future__ import annotations

import sys

import pytest

from mcdpr_gym.cli import UserError, main


def _run(capsys, *argv: str) -> tuple[int, str]:
    rc = main(list(argv))
    return rc, capsys.readouterr().err


def one_line(rc: int, err: str) -> str:
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 1 and "Traceback" not in err, (rc, err)
    return lines[0]


# -- item 19 ------------------------------------------------------------------------------

def test_a_value_error_inside_the_work_is_not_bad_input(tmp_path, capsys, monkeypatch):
    import planners.collaborative

    def broken(*args, **kwargs):
        raise ValueError("an internal bug")

    monkeypatch.setattr(planners.collaborative, "plan_scenario", broken)
    with pytest.raises(ValueError, match="an internal bug") as err:
        main(["plan", "--seed", "1", "--time-limit", "1", "--out", str(tmp_path / "p.json")])
    assert not isinstance(err.value, UserError)


def test_bad_input_is_still_exit_2(tmp_path, capsys):
    line = one_line(*_run(capsys, "plan", "--scenario", str(tmp_path / "none.json"), "--out",
                          str(tmp_path / "p.json")))
    assert "none.json: cannot read" in line
    line = one_line(*_run(capsys, "plan", "--time-limit", "-1", "--out", "p.json"))
    assert "--time-limit" in line
    line = one_line(*_run(capsys, "info", "--preset", "nope"))
    assert "preset 'nope'" in line


def test_an_import_error_inside_an_expert_provider_is_not_an_unknown_expert(tmp_path,
                                                                          monkeypatch):
    from mcdpr_gym.envs import experts

    (tmp_path / "broken_provider.py").write_text("import no_such_dependency_of_it\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setattr(experts, "EXPERT_PROVIDERS", ("broken_provider",))
    with pytest.raises(ModuleNotFoundError) as err:
        experts.make_expert("not-registered")
    assert err.value.name == "no_such_dependency_of_it"
    monkeypatch.setattr(experts, "EXPERT_PROVIDERS", ("no_such_provider_package",))
    with pytest.raises(ValueError, match="unknown"):  # a provider not installed: unknown name
        experts.make_expert("not-registered")


# -- item 10 ------------------------------------------------------------------------------

@pytest.mark.parametrize("command", ["plan", "batch"])
def test_a_planner_whose_extra_is_missing_is_refused_before_running(tmp_path, capsys,
                                                                    monkeypatch, command):
    monkeypatch.setitem(sys.modules, "ompl", None)  # import ompl now raises ImportError
    out = tmp_path / "out"
    if command == "plan":
        argv = ["plan", "--planner", "ompl-rrt", "--time-limit", "1", "--out", str(out)]
    else:
        argv = ["batch", "--runs", "1", "--planners", "adaptive-rrt,ompl-rrt", "--jobs", "1",
                "--time-limit", "1", "--out", str(out)]
    line = one_line(*_run(capsys, *argv))
    assert "ompl" in line and "pip install" in line
    assert not out.exists()  # nothing run, nothing journaled


# -- item 17 ------------------------------------------------------------------------------

def test_a_time_limit_too_short_for_any_attempt_says_so(tmp_path, capsys):
    out = tmp_path / "p.json"
    rc, err = _run(capsys, "plan", "--seed", "1", "--time-limit", "1e-9", "--out", str(out))
    assert rc == 1 and "no plan found: no plan found" not in err, err
    assert "ran out before the first attempt" in err
    import json

    assert "ran out before the first attempt" in json.loads(out.read_text())["message"]


def test_jobs_beyond_the_cpus_are_capped_and_the_label_says_so(capsys):
    import argparse

    from mcdpr_gym.execution import available_cpus
    from planners.cli import check_execution_args, execution_label

    args = argparse.Namespace(backend="local", jobs=1000, ray_address=None, chunk_size=None)
    check_execution_args(args)
    cpus = available_cpus()
    assert args.jobs == cpus and "capped" in capsys.readouterr().err
    assert "1000" not in execution_label(args)
