"""The scripts under scripts/: a bad flag is exit 2 and one line on stderr
naming the flag, before any work (it was a traceback, a run that ignored it, or argparse's
usage on top of the error)."""

from __future__ import annotations

import ast
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]


def _script(name: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(ROOT / "scripts" / name), *args],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)


@pytest.mark.parametrize("name,args,flag", [
    ("bench_model.py", ("--cells", "-1"), "--cells"),
    ("bench_model.py", ("--lp-calls", "abc"), "--lp-calls"),
    ("bench_model.py", ("--repeats", "0"), "--repeats"),
    ("calibrate_gamma.py", ("--seeds", "0"), "--seeds"),
    ("profile_plan.py", ("--seed", "-1"), "--seed"),
    ("profile_plan.py", ("--planner", "nope"), "--planner"),
    ("profile_plan.py", ("--time-limit", "-1"), "--time-limit"),
    ("check_ee_search.py", ("--every", "0"), "--every"),
    ("check_tipping_physics.py", ("--cases", "0"), "--cases"),
    ("check_tipping_physics.py", ("--duration", "-1"), "--duration"),
    ("replay_batch.py", ("--seeds", "0", "--work", "WORK", "--jobs", "0"), "--jobs"),
    ("replay_batch.py", ("--seeds", "0", "--work", "WORK", "--time-limit", "-1"),
     "--time-limit"),
    ("replay_batch.py", ("--seeds", "0", "--work", "WORK", "--preset", "nope"), "--preset"),
    ("replay_batch.py", ("--seeds", "0", "--work", "FILE"), "--work"),
    ("check_expert.py", ("--seeds", "0", "--tip-margin", "-1"), "--tip-margin"),
    ("check_expert.py", ("--seeds", "0", "--planner", "nope"), "--planner"),
    ("bench_execution.py", ("--runs", "0", "--out", "WORK"), "--runs"),
    ("bench_execution.py", ("--tasks", "-1", "--out", "WORK", "--skip-batch"), "--tasks"),
    ("bench_env.py", ("--vector-sizes", "0"), "--vector-sizes"),
    ("bench_env.py", ("--skip", "nope"), "--skip"),
    ("bench_bullet.py", ("--steps", "0"), "--steps"),
    ("bench_bullet.py", ("--seed", "-1"), "--seed"),
    ("bench_ompl_bases.py", ("--seeds", "0", "--time-limit", "-1"), "--time-limit"),
    ("bench_ompl_bases.py", ("--seeds", "0", "--runs-csv", "MISSING"), "missing: cannot read"),
    ("column_contacts.py", ("MISSING",), "missing: expected the folder"),
    ("ee_smoothness.py", ("--seeds", "0", "--weights", "x"), "--weights"),
    ("ee_smoothness.py", ("--seeds", "0", "--jobs", "0"), "--jobs"),
    ("journal_table.py", ("MISSING",), "missing: expected a batch's runs.jsonl"),
    ("physics_rate.py", ("--seeds", "0", "--work", "WORK", "--rates", "0"), "--rates"),
    ("physics_rate.py", ("--seeds", "0", "--work", "FILE"), "--work"),
    ("reward_examples.py", ("--scenario-seed", "-1"), "--scenario-seed"),
    ("check_learned_sampler.py", ("--pool", "0"), "--pool"),
    ("check_learned_sampler.py", ("--model", "MISSING"), "--model"),
    ("train_learned_sampler.py", ("--dataset", "MISSING", "--out", "WORK", "--report", "WORK"),
     "--dataset"),
    ("train_learned_sampler.py", ("--dataset", "FILE", "--out", "WORK", "--report", "WORK"),
     "--dataset"),
    ("train_learned_sampler.py", ("--dataset", "FILE", "--out", "WORK", "--report", "WORK",
                                  "--val-share", "1.5"), "--val-share"),
    ("bench_learned_sampler.py", ("--model", "MISSING", "--work", "WORK"), "--model"),
    ("bench_learned_sampler.py", ("--model", "FILE", "--work", "WORK"), "--model"),  # not one
    ("bench_learned_sampler.py", ("--model", "checkpoints/sampler_flow.pt", "--work", "FILE"),
     "--work"),
    ("check_learned_sampler.py", ("--seeds", "0", "--out", "DIR"), "--out"),  # a folder
    ("reward_examples.py", ("--scenario-seed", str(2**64)), "--scenario-seed"),
    ("bench_learned_sampler.py", ("--model", "FILE", "--work", "WORK", "--pool", "0"), "--pool"),
    ("bench_learned_sampler.py", ("--model", "FILE", "--work", "WORK", "--time-limit", "0"),
     "--time-limit"),
    ("bench_learned_sampler.py", ("--model", "FILE", "--work", "WORK", "--param", "nope=1"),
     "--param"),
    ("bench_learned_sampler.py", ("--model", "FILE", "--work", "WORK", "--param", "eta"),
     "--param"),
    ("bench_learned_sampler.py", ("--model", "FILE", "--work", "WORK", "--walk", "nope"),
     "--walk"),
    ("bench_learned_sampler.py", ("--model", "checkpoints/sampler_flow.pt", "--work", "WORK",
                                  "--walk", "learned"), "--walk"),  # a flow draws no routes
    ("plot_route_walks.py", ("--seeds", "0", "--out", "DIR"), "--out"),  # a folder
    ("plot_route_walks.py", ("--seeds", "x", "--out", "FILE"), "--seeds"),
    ("plot_route_walks.py", ("--max-iterations", "0", "--out", "FILE"), "--max-iterations"),
])
def test_a_bad_flag_of_a_script_is_exit_2_with_one_line(tmp_path, name, args, flag):
    blocker = tmp_path / "file"
    blocker.write_text("x", encoding="utf-8")
    places = {"WORK": str(tmp_path / "work"), "FILE": str(blocker),
              "MISSING": str(tmp_path / "missing"), "DIR": str(tmp_path)}
    r = _script(name, *(places.get(a, a) for a in args))
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, (r.returncode, r.stderr[-2000:])
    assert lines[0].startswith(f"{name}: error: ") and flag in lines[0], lines[0]
    assert not list(tmp_path.glob("work/*/*"))  # nothing planned or written


def test_replay_batch_summary_survives_a_crashed_run(monkeypatch):
    """A run that raised is recorded without its figures; the summary at the end of the batch
    (after hours of work) must not fail on it with a KeyError."""
    spec = importlib.util.spec_from_file_location("replay_batch",
                                                  ROOT / "scripts" / "replay_batch.py")
    assert spec is not None and spec.loader is not None
    replay_batch = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, "replay_batch", replay_batch)  # for its dataclass
    spec.loader.exec_module(replay_batch)
    rows = [{"seed": 1, "planned": False, "message": "RuntimeError: boom"},
            {"seed": 2, "planned": False, "message": "no plan", "plan_cpu_s": 3.0}]
    text = replay_batch.summarise(rows)
    assert "| median planning CPU time [s] | 3.00 |" in text


def test_check_ee_search_without_a_successful_plan_says_so_in_one_line():
    """No plan within the budget: one line and exit 1, not a NameError traceback."""
    r = _script("check_ee_search.py", "--seeds", "1", "--time-limit", "0.001")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 1 and len(lines) == 1, (r.returncode, r.stderr[-2000:])
    assert "no plan of scenarios 0..0 succeeded within 0.001 s" in lines[0]


def test_plot_training_draws_a_real_runs_curves_and_refuses_a_folder_without_one(tmp_path):
    from mcdpr_gym.cli import main

    assert main(["train", "--algo", "ppo", "--env", "mcdpr_gym/MCDPRKinematic-v0", "--steps",
                 "64", "--eval-freq", "0", "--checkpoint-freq", "0", "--max-episode-steps", "4",
                 "--runs-dir", str(tmp_path / "runs"), "--hp", "n_steps=16", "--hp",
                 "batch_size=16", "--hp", "n_envs=2", "--curriculum", "0.5", "--quiet"]) == 0
    (run,) = (tmp_path / "runs").iterdir()
    r = _script("plot_training.py", str(run), "--out", str(tmp_path / "curve.png"))
    assert r.returncode == 0, r.stderr[-2000:]
    assert "curriculum: level 0 from" in r.stdout and "training success" in r.stdout
    assert (tmp_path / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    r = _script("plot_training.py", str(tmp_path), "--out", str(tmp_path / "none.png"))
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "no TensorBoard events" in lines[0]
    assert not (tmp_path / "none.png").exists()


@pytest.mark.parametrize("name", ["bench_ompl_bases.py", "journal_table.py", "replay_batch.py"])
def test_a_scripts_help_gives_the_whole_first_paragraph_of_its_docstring(name):
    # it gave the docstring's first line, cut mid-sentence ("… and our full plan, on")
    out = _script(name, "--help")
    assert out.returncode == 0
    doc = ast.get_docstring(ast.parse((ROOT / "scripts" / name).read_text()))
    first = " ".join(doc.split("\n\n")[0].split())
    assert first.endswith((".", "?", ":"))
    assert first in " ".join(out.stdout.split())


SCRIPTS_WITH_PARSER = sorted(p.name for p in (ROOT / "scripts").glob("*.py")
                             if "script_parser" in p.read_text(encoding="utf-8"))


@pytest.mark.parametrize("name", SCRIPTS_WITH_PARSER)
def test_a_scripts_help_explains_every_option_with_its_default_once(name):
    """Every option has help text, shows a default at most once and never "(default:
    None)" (a trial found options with no help at all, and defaults not shown)."""
    import re

    out = _script(name, "--help")
    assert out.returncode == 0, out.stderr[-500:]
    entries: list[list[str]] = []  # each option's lines: "  --flag METAVAR  help", then more
    for line in out.stdout.split("options:", 1)[1].splitlines():
        if re.match(r"^  -", line):
            entries.append([line])
        elif entries and line.startswith("   "):
            entries[-1].append(line)
    assert entries, name
    for first, *more in entries:
        flag, _, text = first.strip().partition("  ")
        text = " ".join((text + " " + " ".join(more)).split())
        assert text, (name, flag)
        assert "(default: None)" not in text and text.count("(default:") <= 1, (name, text)


def test_compare_runs_pairs_the_seeds_and_counts_those_that_ended_alike(tmp_path):
    from planners.batch import COLUMNS, rows_to_csv

    def row(seed, cpu, iterations, success=True, gamma=0.9):
        return {**dict.fromkeys(COLUMNS, ""), "planner": "adaptive-rrt", "seed": seed,
                "success": success, "planning_time_s": cpu, "wall_time_s": cpu,
                "gamma_avg": gamma if success else float("nan"), "iterations": iterations,
                "collision_checks": 1000 * cpu}

    before = [row(0, 1.0, 10), row(1, 2.0, 20), row(2, 4.0, 30, success=False)]
    after = [row(0, 0.5, 10), row(1, 1.0, 21), row(2, 4.0, 30, success=False), row(3, 1.0, 5)]
    for rows in (before, after):  # a run that failed before planning: no checks, no time
        rows.append({**row(4, 1.0, 0, success=False), "collision_checks": None,
                     "planning_time_s": None, "iterations": None})
    (tmp_path / "a.csv").write_text(rows_to_csv(before))
    (tmp_path / "b.csv").write_text(rows_to_csv(after))
    r = _script("compare_runs.py", str(tmp_path / "a.csv"), str(tmp_path / "b.csv"))
    assert r.returncode == 0, r.stderr
    assert "4 seeds in both" in r.stdout  # seed 3 is in one batch only
    assert "CPU after / before: median 0.500" in r.stdout and "3 seeds)" in r.stdout
    assert "ended alike (success, iterations, γ): 3 of 4; not: 1" in r.stdout  # NaN γ alike
    assert "failed before: 2, 4" in r.stdout and "failed after: 2, 4" in r.stdout
    bad = _script("compare_runs.py", str(tmp_path / "a.csv"), str(tmp_path / "b.csv"),
                  "--planner", "nope")
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1


def test_plot_route_walks_draws_the_three_searches_and_the_walks_save_iterations(tmp_path):
    """Scenario 100002 (held out): the plain search, then the visibility route's and the
    oracle's walks, one line each, and the PNG; the walked searches need fewer iterations."""
    out = tmp_path / "walks.png"
    r = _script("plot_route_walks.py", "--seeds", "100002", "--out", str(out))
    assert r.returncode == 0, r.stderr[-2000:]
    lines = [x for x in r.stdout.splitlines() if x.startswith("seed 100002")]
    iters = {x.split()[2].rstrip(":"): int(x.split("iterations ")[1].split(",")[0])
             for x in lines}
    assert set(iters) == {"plain", "visibility", "oracle"}
    assert iters["visibility"] < iters["plain"] and iters["oracle"] < iters["plain"]
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
