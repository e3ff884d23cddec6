"""The execution layer: local and Ray backends give the same per-seed results, a task that raises
is recorded and the run goes on, an interrupted run resumes to the same table.

Ray tests share one local Ray of 2 CPUs (started once for the module); they skip when Ray is not
installed (CI installs the ``ray`` extra)."""

from __future__ import annotations

import csv
import json
import math
import os
import re
import signal
import subprocess
import sys
import time

import pytest

from mcdpr_gym import execution
from mcdpr_gym.execution import Journal, TaskError, chunks, default_chunk_size, run_tasks
from planners.batch import RunSpec, run_batch

TIMING = {"planning_time_s", "wall_time_s", "compute_s", "plan_time_s"}


def untimed(rows):
    """Rows without their timing columns (the only ones that differ between runs)."""
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


@pytest.fixture(scope="module")
def ray_cluster():
    ray = pytest.importorskip("ray", reason="the ray extra is not installed")
    ray.init(**execution.ray_init_kwargs(jobs=2))
    yield ray
    ray.shutdown()


# -- run_tasks ------------------------------------------------------------------------------

def test_chunks_cover_every_task_once_in_order():
    parts = chunks(list("abcdefg"), 3)
    assert [len(c) for c in parts] == [3, 3, 1]
    assert [t for c in parts for t in c] == list(enumerate("abcdefg"))
    assert default_chunk_size(10, 2) == 1 and default_chunk_size(10**5, 64) == 16


@pytest.mark.parametrize("jobs", [1, 2])
def test_local_backend_records_a_raising_task_and_goes_on(jobs):
    out = dict(run_tasks(math.sqrt, [4.0, -1.0, 9.0, 16.0], "local", jobs=jobs))
    assert out[0] == 2.0 and out[2] == 3.0 and out[3] == 4.0
    assert out[1] == TaskError("ValueError: math domain error")


def test_ray_backend_records_a_raising_task_and_goes_on(ray_cluster):
    out = dict(run_tasks(math.sqrt, [4.0, -1.0, 9.0, 16.0, 25.0], "ray", chunk_size=2))
    assert [out[i] for i in (0, 2, 3, 4)] == [2.0, 3.0, 4.0, 5.0]
    assert out[1] == TaskError("ValueError: math domain error")
    assert ray_cluster.is_initialized()  # a Ray the caller started is left running
    many = dict(run_tasks(abs, list(range(-40, 0)), "ray", chunk_size=1))  # > IN_FLIGHT · CPUs
    assert many == {i: 40 - i for i in range(40)}


@pytest.mark.parametrize("backend,jobs,address,chunk,needle", [
    ("dask", None, None, None, "--backend 'dask'"),
    ("local", 0, None, None, "--jobs = 0"),
    ("local", 2, None, -1, "--chunk-size = -1"),
    ("local", 2, "auto", None, "--ray-address: only with --backend ray"),
])
def test_bad_execution_arguments_name_the_flag(backend, jobs, address, chunk, needle):
    with pytest.raises(ValueError, match=re.escape(needle)):
        list(run_tasks(abs, [1], backend, jobs=jobs, ray_address=address, chunk_size=chunk))


def test_a_crashed_worker_is_not_recorded_so_the_next_run_retries(tmp_path):
    journal = tmp_path / "j.jsonl"
    rows = execution.run_journaled(os._exit, [3, 3], [{"seed": 0}, {"seed": 1}],
                                   lambda i, msg: {"seed": i, "error": msg}, journal=journal,
                                   progress=False, jobs=2)
    assert all("BrokenProcessPool" in r["error"] for r in rows)  # the process died: os._exit
    assert not journal.exists() or Journal(journal).rows == {}


def test_journal_skips_a_truncated_line_and_keeps_nan_as_null(tmp_path):
    path = tmp_path / "j.jsonl"
    Journal(path).add({"seed": 1}, {"x": float("nan"), "y": 2})
    with open(path, "a", encoding="utf-8") as fh:
        fh.write('{"spec": {"seed": 2}, "row": {"x"')  # killed while writing
    book = Journal(path)
    assert {"seed": 1} in book and {"seed": 2} not in book
    assert book.get({"seed": 1}) == {"x": None, "y": 2}
    book.add({"seed": 2}, {"x": 1.0})  # starts on a line of its own
    again = Journal(path)
    assert again.get({"seed": 2}) == {"x": 1.0} and len(again.rows) == 2


# -- mcdpr batch: same rows on every backend ------------------------------------------------

EASY = [RunSpec("adaptive-rrt", s, 30.0) for s in (2, 3)]  # each plans in about 2 s


def test_batch_rows_do_not_depend_on_backend_or_workers(ray_cluster):
    one = run_batch(EASY, jobs=1, progress=False)
    two = run_batch(EASY, jobs=2, progress=False)
    ray_rows = run_batch(EASY, backend="ray", progress=False)
    assert all(r["success"] for r in one)
    assert untimed(one) == untimed(two) == untimed(ray_rows)


def test_a_run_that_raises_in_a_worker_is_recorded_and_the_batch_goes_on(tmp_path):
    specs = [RunSpec("adaptive-rrt", 2, 30.0), RunSpec("no-such-planner", 2, 1.0),
             RunSpec("adaptive-rrt", 8, 30.0)]
    rows = run_batch(specs, jobs=2, progress=False, journal=tmp_path / "runs.jsonl")
    assert [r["success"] for r in rows] == [True, False, True]
    assert "no-such-planner" in rows[1]["message"]
    assert len(Journal(tmp_path / "runs.jsonl").rows) == 3


def test_an_interrupted_batch_resumes_to_the_same_rows(tmp_path, monkeypatch):
    import planners.batch as batch_module

    journal = tmp_path / "runs.jsonl"
    real, calls = batch_module.run_one, []

    def interrupted(spec):
        if calls:
            raise KeyboardInterrupt  # Ctrl-C during the second run
        calls.append(spec)
        return real(spec)

    monkeypatch.setattr(batch_module, "run_one", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_batch(EASY, jobs=1, progress=False, journal=journal)
    monkeypatch.setattr(batch_module, "run_one", real)
    assert len(Journal(journal).rows) == 1
    resumed = run_batch(EASY, jobs=1, progress=False, journal=journal)
    assert untimed(resumed) == untimed(run_batch(EASY, jobs=1, progress=False))


# -- mcdpr benchmark: killed and resumed ----------------------------------------------------

def mcdpr(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "mcdpr_gym.cli", *args], capture_output=True,
                          text=True, timeout=timeout)


BENCH = ("benchmark", "--agents", "zero,random", "--episodes", "4", "--first-seed", "100000",
         "--max-episode-steps", "400", "--quiet")


def read_csv(path):
    with open(path, newline="", encoding="utf-8") as fh:
        return [{k: v for k, v in r.items() if k not in TIMING} for r in csv.DictReader(fh)]


@pytest.fixture(scope="module")
def full_benchmark(tmp_path_factory):
    """episodes.csv of an uninterrupted benchmark, in this process's one worker."""
    out = tmp_path_factory.mktemp("full")
    r = mcdpr(*BENCH, "--jobs", "1", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out / "episodes.csv"


def test_the_same_benchmark_command_on_ray_gives_the_same_episodes(full_benchmark, tmp_path):
    pytest.importorskip("ray", reason="the ray extra is not installed")
    r = mcdpr(*BENCH, "--backend", "ray", "--jobs", "2", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    assert "2 Ray worker(s)" in (tmp_path / "table.md").read_text(encoding="utf-8")
    assert read_csv(tmp_path / "episodes.csv") == read_csv(full_benchmark)


def test_a_killed_benchmark_resumes_to_the_same_episodes(full_benchmark, tmp_path):
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "mcdpr_gym.cli", *BENCH, "--jobs", "1",
                             "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    journal = out / "episodes.jsonl"
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline and proc.poll() is None:
        if journal.exists() and journal.read_text(encoding="utf-8").count("\n") >= 2:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = journal.read_text(encoding="utf-8").count("\n")
    assert 2 <= done < 8, f"{done} episodes recorded when killed"
    assert not (out / "table.md").exists()
    again = mcdpr(*BENCH, "--jobs", "2", "--out", str(out))
    assert again.returncode == 0, again.stderr
    assert read_csv(out / "episodes.csv") == read_csv(full_benchmark)
    assert len({json.dumps(json.loads(line)["spec"], sort_keys=True)
                for line in journal.read_text(encoding="utf-8").splitlines()}) == 8


def test_an_agent_that_raises_is_recorded_per_episode_and_the_others_go_on(tmp_path):
    """The execution layer records an episode that raises and runs the rest (two workers).
    The agent here raises because its model file is not one; ``mcdpr benchmark`` refuses such a
    file before any episode (tests/agents/test_cli_inputs.py), so the API is driven directly."""
    pytest.importorskip("stable_baselines3", reason="the learn extra is not installed")
    from agents.benchmark import parse_agents, run_benchmark

    bad = tmp_path / "broken.zip"
    bad.write_bytes(b"not a zip file")
    rows = run_benchmark(parse_agents(f"zero,ppo={bad}"), [100000, 100001],
                         "mcdpr_gym/MCDPRKinematic-v0", progress=False, max_steps=20, jobs=2)
    assert [row["termination"] for row in rows[:2]] == ["time limit"] * 2
    assert [row["termination"] for row in rows[2:]] == ["error"] * 2
    assert all("not a PPO or SAC model" in row["error"] for row in rows[2:])


def test_an_unreachable_ray_address_is_refused_at_once():
    """Ray retries an address where nothing listens for minutes (a benchmark hung past 170 s):
    the address is tried first, with a short timeout."""
    import socket
    import time

    from mcdpr_gym.execution import check_ray_address

    with socket.socket() as server, socket.socket() as deaf:
        server.bind(("127.0.0.1", 0))
        server.listen()
        port = server.getsockname()[1]
        check_ray_address(f"127.0.0.1:{port}")  # a port that answers
        check_ray_address(f"ray://127.0.0.1:{port}")
        deaf.bind(("127.0.0.1", 0))  # held, so no one else takes it, but not listening
        t0 = time.monotonic()
        with pytest.raises(ValueError, match=r"--ray-address 127.0.0.1:\d+: nothing answers"):
            check_ray_address(f"127.0.0.1:{deaf.getsockname()[1]}")
        assert time.monotonic() - t0 < 10.0
    with pytest.raises(ValueError, match="port 99999 is not in 1-65535"):
        check_ray_address("127.0.0.1:99999")
    with pytest.raises(ValueError, match=r"cannot resolve the host 'no-such-host\.invalid'"):
        check_ray_address("no-such-host.invalid:6379")
    check_ray_address("auto")  # left to Ray
