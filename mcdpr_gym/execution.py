"""One execution layer for the long commands: ``mcdpr batch``, ``demos`` and ``benchmark``.

:func:`run_tasks` maps a function over independent tasks and yields ``(index, result)`` pairs as
the tasks finish, on one of two backends:

* ``local`` (default): ``jobs`` single-threaded worker processes (``spawn``) of a
  :class:`~concurrent.futures.ProcessPoolExecutor`, ``jobs`` = the CPUs this process may use by
  default; ``jobs = 1`` runs the tasks in this process, one after the other.
* ``ray``: one Ray task per chunk of tasks (``num_cpus = 1`` each), on a local Ray instance of
  ``jobs`` CPUs, or on the cluster at ``ray_address`` (``"auto"``: the one this machine belongs
  to). Chunks come back as they finish (``ray.wait``), so a long run streams its results.

A task that raises does not stop the run: its result is a :class:`TaskError` with the exception's
type and text. Results never depend on the backend, the number of workers or the chunking: every
task carries its own seed (one scenario seed per task), and workers are single-threaded
(:data:`THREAD_VARS` = 1 before NumPy is imported).

:class:`Journal` is the resume record shared by the commands: one JSON line per finished task,
appended and fsync-ed as results arrive; a command run again skips the tasks recorded there.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

BACKENDS = ("local", "ray")
IN_FLIGHT = 4  # Ray chunks submitted ahead per CPU of the cluster [-]
PARENT_POLL_S = 0.5  # how often a local worker checks that the process that started it lives [s]
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@dataclass(frozen=True)
class TaskError:
    """The result of a task that raised: ``"TypeName: message"`` on one line. ``retry``: the
    task itself did not fail, its worker or the backend did (a crashed process, a lost Ray
    node); such results are not recorded in a journal, so running the command again retries
    them."""

    message: str
    retry: bool = False


def _infrastructure_error(exc: BaseException) -> TaskError:
    """The :class:`TaskError` of tasks whose worker or backend failed (retried on resume)."""
    return TaskError(one_line(f"{type(exc).__name__}: {exc}"), retry=True)


def available_cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS, Windows
        return os.cpu_count() or 1


def check_backend(backend: str, jobs: int | None, ray_address: str | None = None,
                  chunk_size: int | None = None) -> None:
    """``ValueError`` naming the flag for an unknown backend, ``jobs < 1``, ``chunk_size < 1``,
    an address without Ray, or a Ray backend without the ``ray`` package."""
    if backend not in BACKENDS:
        raise ValueError(f"--backend {backend!r}: expected one of {', '.join(BACKENDS)}")
    if jobs is not None and jobs < 1:
        raise ValueError(f"--jobs = {jobs}: expected an integer ≥ 1")
    if chunk_size is not None and chunk_size < 1:
        raise ValueError(f"--chunk-size = {chunk_size}: expected an integer ≥ 1")
    if ray_address is not None and backend != "ray":
        raise ValueError("--ray-address: only with --backend ray")
    if backend == "ray":
        try:
            import ray  # noqa: F401
        except ModuleNotFoundError:
            raise ValueError("--backend ray: the ray package is not installed; "
                             "pip install 'mcdpr-gym[ray]'") from None


def single_thread_env() -> None:
    """One BLAS/OpenMP thread in this process (effective before NumPy's import)."""
    for name in THREAD_VARS:
        os.environ[name] = "1"


def exit_with_parent(parent_pid: int, poll_s: float = PARENT_POLL_S) -> None:
    """End this process within about ``poll_s`` seconds of the death of ``parent_pid``, the
    process that started it, however that process died (``SIGKILL`` included, which runs no
    clean-up there). A daemon thread compares ``os.getppid()`` with ``parent_pid``: a process
    whose parent died is given a new one. Without this, the workers of a killed run wait for
    tasks forever, and keep multiprocessing's resource tracker alive with them."""
    import threading
    import time

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(1)  # no clean-up to do: the results had nowhere to go

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def pool_worker_init(parent_pid: int) -> None:
    """Initializer of the local backend's workers: single-threaded, ending with their parent."""
    single_thread_env()
    exit_with_parent(parent_pid)


@contextlib.contextmanager
def single_threaded_children() -> Iterator[None]:
    """Set :data:`THREAD_VARS` to 1 in this process's environment while the block runs, so that
    worker processes started in it inherit them before they import NumPy; restored after."""
    saved = {name: os.environ.get(name) for name in THREAD_VARS}
    single_thread_env()
    try:
        yield
    finally:
        for name, value in saved.items():
            if value is None:
                os.environ.pop(name, None)
            else:
                os.environ[name] = value


def one_line(text: str) -> str:
    """``text`` with its line breaks replaced by spaces (one CSV cell, one log line)."""
    return " ".join(str(text).split())


def guarded(fn: Callable[[Any], Any], task: Any) -> Any:
    """``fn(task)``, or a :class:`TaskError` if it raised."""
    try:
        return fn(task)
    except Exception as exc:
        return TaskError(one_line(f"{type(exc).__name__}: {exc}"))


def run_chunk(fn: Callable[[Any], Any], chunk: Sequence[tuple[int, Any]]
              ) -> list[tuple[int, Any]]:
    """``(index, guarded(fn, task))`` for every ``(index, task)`` of ``chunk`` (a worker's job)."""
    return [(i, guarded(fn, task)) for i, task in chunk]


def chunks(tasks: Sequence[Any], size: int) -> list[list[tuple[int, Any]]]:
    """``tasks`` with their indices, in consecutive chunks of ``size`` (≥ 1)."""
    indexed = list(enumerate(tasks))
    return [indexed[k:k + size] for k in range(0, len(indexed), size)]


def default_chunk_size(n_tasks: int, workers: int) -> int:
    """About eight chunks per worker, at most 16 tasks each (small chunks lose little when a
    run is killed; larger ones amortise Ray's per-task overhead on long runs)."""
    return max(1, min(16, math.ceil(n_tasks / (8 * max(1, workers)))))


def run_tasks(fn: Callable[[Any], Any], tasks: Sequence[Any], backend: str = "local",
              jobs: int | None = None, ray_address: str | None = None,
              chunk_size: int | None = None) -> Iterator[tuple[int, Any]]:
    """Yield ``(index, fn(tasks[index]))`` — a :class:`TaskError` for a task that raised — as the
    tasks finish (any order). ``fn`` and the tasks must be picklable (a module-level function,
    plain data). ``jobs``: workers (default: the CPUs available; ignored with ``ray_address``,
    where the cluster decides); ``jobs = 1`` on the local backend runs the tasks in this process,
    with this process's thread settings (set ``OMP_NUM_THREADS=1`` etc. for single-threaded
    runs there). ``chunk_size``: tasks per worker job (default 1 locally,
    :func:`default_chunk_size` on Ray)."""
    check_backend(backend, jobs, ray_address, chunk_size)
    if not tasks:
        return
    if backend == "ray":
        yield from _run_ray(fn, tasks, jobs, ray_address, chunk_size)
        return
    jobs = jobs or available_cpus()
    if jobs == 1:  # in this process, with its thread settings
        for i, task in enumerate(tasks):
            yield i, guarded(fn, task)
        return
    yield from _run_pool(fn, tasks, jobs, chunk_size or 1)


def _run_pool(fn: Callable[[Any], Any], tasks: Sequence[Any], jobs: int, size: int
              ) -> Iterator[tuple[int, Any]]:
    """The local backend: a ``spawn`` pool of ``jobs`` single-threaded processes. A worker that
    dies (a crash, not an exception) fails the tasks of its chunk and of every chunk not yet
    finished, each with the pool's error. Workers end with this process, even when it is
    killed (:func:`exit_with_parent`)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with single_threaded_children():
        pool = ProcessPoolExecutor(max_workers=min(jobs, len(tasks)),
                                   mp_context=multiprocessing.get_context("spawn"),
                                   initializer=pool_worker_init, initargs=(os.getpid(),))
        try:
            futures = {pool.submit(run_chunk, fn, c): c for c in chunks(tasks, size)}
            for fut in as_completed(futures):
                try:
                    yield from fut.result()
                except Exception as exc:  # the worker died, or its result did not come back
                    err = _infrastructure_error(exc)
                    yield from ((i, err) for i, _ in futures[fut])
        finally:
            pool.shutdown(wait=False, cancel_futures=True)


def ray_init_kwargs(jobs: int | None = None, address: str | None = None) -> dict[str, Any]:
    """``ray.init`` arguments: the cluster at ``address``, or a local Ray of ``jobs`` CPUs (default:
    those available) without dashboard whose workers run at niceness 0 (Ray's default, 15, makes
    them yield to any other process: on a shared machine a planner with a wall-clock budget would
    then plan less on Ray than on the local backend). Workers are single-threaded."""
    runtime_env = {"env_vars": dict.fromkeys(THREAD_VARS, "1")}
    common = {"log_to_driver": False, "configure_logging": False, "runtime_env": runtime_env}
    if address:
        return {"address": address, **common}
    return {"num_cpus": jobs or available_cpus(), "include_dashboard": False,
            "_system_config": {"worker_niceness": 0}, **common}


RAY_CONNECT_TIMEOUT_S = 5.0  # how long a --ray-address gets to accept a connection [s]


def check_ray_address(address: str, timeout: float = RAY_CONNECT_TIMEOUT_S) -> None:
    """``ValueError`` naming ``--ray-address`` when nothing accepts a TCP connection at
    ``address`` (``HOST:PORT`` or ``ray://HOST:PORT``; ``auto`` is left to Ray) within
    ``timeout`` [s]: Ray itself retries an unreachable cluster for minutes."""
    import socket

    target = address.removeprefix("ray://")
    host, sep, port = target.rpartition(":")
    if address == "auto" or not sep or not port.isdigit():
        return
    if not 1 <= int(port) <= 65535:
        raise ValueError(f"--ray-address {address}: port {port} is not in 1-65535")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout).close()
    except socket.gaierror as exc:
        raise ValueError(f"--ray-address {address}: cannot resolve the host {host!r} "
                         f"({exc.strerror or exc})") from None
    except OSError as exc:
        raise ValueError(f"--ray-address {address}: nothing answers there within {timeout:g} s "
                         f"({exc.strerror or exc})") from None


def start_ray(jobs: int | None = None, address: str | None = None) -> bool:
    """Start (or connect to) Ray unless it is running; True if this call started it.
    ``ValueError`` naming the flag when Ray does not start or the cluster does not answer."""
    import ray

    if ray.is_initialized():
        return False
    if address:
        check_ray_address(address)
    try:
        ray.init(**ray_init_kwargs(jobs, address))
    except Exception as exc:  # no cluster there, a version mismatch, no room for a local Ray
        where = f"--ray-address {address}" if address else "--backend ray"
        raise ValueError(f"{where}: Ray did not start ({one_line(str(exc))})") from None
    return True


@contextlib.contextmanager
def backend_session(backend: str, jobs: int | None = None, address: str | None = None
                    ) -> Iterator[None]:
    """Ray started (or connected to) for the block, then shut down if the block started it;
    nothing for the local backend. Lets a command fail on a bad address before it prints."""
    if backend != "ray":
        yield
        return
    import ray

    started = start_ray(jobs, address)
    try:
        yield
    finally:
        if started:
            ray.shutdown()


def _run_ray(fn: Callable[[Any], Any], tasks: Sequence[Any], jobs: int | None,
             address: str | None, size: int | None) -> Iterator[tuple[int, Any]]:
    """The Ray backend: one task per chunk, at most :data:`IN_FLIGHT` chunks per CPU submitted at
    a time (the next goes out as one comes back, so ``ray.wait`` looks at a short list however
    many tasks there are), results streamed back in the order they finish. A Ray it started
    itself is shut down at the end; one already initialised is left running."""
    import ray

    started = start_ray(jobs, address)
    pending: dict[Any, list[tuple[int, Any]]] = {}
    try:
        workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        remote = ray.remote(num_cpus=1, max_retries=0)(run_chunk)
        fn_ref = ray.put(fn)
        todo = iter(chunks(tasks, size or default_chunk_size(len(tasks), workers)))

        def submit(k: int) -> None:
            for c in itertools.islice(todo, k):
                pending[remote.remote(fn_ref, c)] = c

        submit(IN_FLIGHT * workers)
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            for ref in ready:
                chunk = pending.pop(ref)
                submit(1)
                try:
                    yield from ray.get(ref)
                except Exception as exc:  # the worker process died (RayTaskError is caught in it)
                    err = _infrastructure_error(exc)
                    yield from ((i, err) for i, _ in chunk)
    finally:
        for ref in pending:  # a run stopped early: drop what has not finished
            ray.cancel(ref, force=True)
        if started:
            ray.shutdown()


# -- progress and resume ------------------------------------------------------------------

class _TextProgress:
    """Fallback progress report on stderr when tqdm is not installed: one line per task."""

    def __init__(self, total: int, desc: str) -> None:
        self.total, self.n, self.desc = total, 0, desc

    def update(self, k: int = 1) -> None:
        self.n += k
        print(f"{self.desc}: {self.n}/{self.total}", file=sys.stderr, flush=True)

    def close(self) -> None:
        """Nothing to release."""


def progress_bar(total: int, desc: str = "batch", unit: str = "run",
                 disable: bool = False) -> Any:
    """A tqdm bar on stderr (or a plain-text fallback) counting ``total`` tasks."""
    try:
        from tqdm import tqdm
    except ModuleNotFoundError:
        return _TextProgress(total, desc)
    return tqdm(total=total, file=sys.stderr, unit=unit, desc=desc, dynamic_ncols=True,
                disable=disable)


def spec_key(spec: dict[str, Any]) -> str:
    """The canonical text of a task's spec (sorted JSON), the journal's key."""
    return json.dumps(spec, sort_keys=True, allow_nan=False)


def spec_digest(spec: dict[str, Any]) -> str:
    """12 hex digits identifying a spec: the suffix of the files a task leaves beside the journal,
    so that runs of other settings in the same folder never share a file."""
    import hashlib

    return hashlib.sha256(spec_key(spec).encode()).hexdigest()[:12]


def json_value(value: Any) -> Any:
    """``value`` as JSON can hold it: NaN and infinities become None."""
    return None if isinstance(value, float) and not math.isfinite(value) else value


def _journal_line(raw: bytes) -> dict[str, Any] | None:
    """One journal line as ``{"spec": dict, "row": dict}``, or None when it is not UTF-8 JSON of
    that shape (a cut line, a hand edit, another program's output)."""
    try:
        doc = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        return None
    if not (isinstance(doc, dict) and isinstance(doc.get("spec"), dict)
            and isinstance(doc.get("row"), dict)):
        return None
    try:
        spec_key(doc["spec"])
    except (TypeError, ValueError):
        return None
    return doc


class JournalInUse(ValueError):
    """Another run holds the journal's lock (two runs on one output folder)."""


@contextlib.contextmanager
def journal_lock(path: str | os.PathLike[str]) -> Iterator[None]:
    """Hold ``PATH.lock`` (an advisory ``flock``) while the block runs: a second run on the same
    journal raises :class:`JournalInUse` at once instead of running everything twice. The lock
    goes with the process, so a killed run leaves none behind."""
    import fcntl

    lock_path = os.fspath(path) + ".lock"
    os.makedirs(os.path.dirname(os.path.abspath(lock_path)), exist_ok=True)
    fd = os.open(lock_path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise JournalInUse(f"{os.path.dirname(os.path.abspath(lock_path))}: in use by "
                               f"another run (lock {lock_path})") from None
        yield
    finally:
        os.close(fd)


class Journal:
    """Finished tasks of a run, one JSON line each (``{"spec": {...}, "row": {...}}``), appended
    and fsync-ed as they come; a truncated last line (a killed run) is ignored on reading. Specs
    are plain JSON dicts; NaN values are stored as null."""

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.path = os.fspath(path)
        self.rows: dict[str, dict[str, Any]] = {}
        self._cut = False  # the file ends in a line cut by a kill: start on a new line
        if os.path.exists(self.path):
            with open(self.path, "rb") as fh:
                fh.seek(0, os.SEEK_END)
                if fh.tell():
                    fh.seek(-1, os.SEEK_END)
                    self._cut = fh.read(1) != b"\n"
            with open(self.path, "rb") as fh:
                lines = fh.read().split(b"\n")
            skipped = []
            for number, raw in enumerate(lines, start=1):
                if not raw.strip():
                    continue
                doc = _journal_line(raw)
                if doc is None:
                    if not (number == len(lines) and self._cut):  # a cut last line is expected
                        skipped.append(number)
                    continue
                self.rows[spec_key(doc["spec"])] = doc["row"]
            if skipped:
                shown = ", ".join(map(str, skipped[:5])) + (" …" if len(skipped) > 5 else "")
                print(f"{self.path}: {len(skipped)} unreadable line(s) ({shown}) ignored; their "
                      "runs are run again", file=sys.stderr)

    def __contains__(self, spec: dict[str, Any]) -> bool:
        return spec_key(spec) in self.rows

    def get(self, spec: dict[str, Any]) -> dict[str, Any]:
        """The recorded row of ``spec`` (``KeyError`` if none)."""
        return self.rows[spec_key(spec)]

    def add(self, spec: dict[str, Any], row: dict[str, Any]) -> None:
        """Record ``row`` as the result of ``spec``, on disk at once."""
        clean = {k: json_value(v) for k, v in row.items()}
        self.rows[spec_key(spec)] = clean
        os.makedirs(os.path.dirname(os.path.abspath(self.path)), exist_ok=True)
        with open(self.path, "a", encoding="utf-8") as fh:
            if self._cut:
                fh.write("\n")
                self._cut = False
            fh.write(json.dumps({"spec": spec, "row": clean}, allow_nan=False) + "\n")
            fh.flush()
            os.fsync(fh.fileno())


def run_journaled(fn: Callable[[Any], Any], tasks: Sequence[Any], specs: Sequence[dict[str, Any]],
                  failed: Callable[[int, str], dict[str, Any]],
                  journal: str | os.PathLike[str] | None = None, desc: str = "batch",
                  unit: str = "run", progress: bool = True, backend: str = "local",
                  jobs: int | None = None, ray_address: str | None = None,
                  chunk_size: int | None = None,
                  arrived: Callable[[int, Any], dict[str, Any]] | None = None
                  ) -> list[dict[str, Any]]:
    """Rows of all ``tasks``, in the order of ``tasks``: ``fn(task)`` is the row dict, or, with
    ``arrived``, what ``arrived(i, result)`` makes of it in this process before it is recorded
    (e.g. saving the bulky part of a result to a file here, where the output is, rather than on
    a worker's machine).

    ``specs[i]`` is the JSON identity of ``tasks[i]`` in the ``journal`` file: tasks already
    recorded there are not run again and their recorded rows are returned (NaN as None); every
    new row is recorded as soon as it arrives. A task that raised gets ``failed(i, message)``;
    one whose worker or backend failed too, but it is not recorded (the next run retries it).
    The backend arguments are those of :func:`run_tasks`."""
    if len(specs) != len(tasks):
        raise ValueError(f"specs: {len(specs)} for {len(tasks)} tasks, expected one per task")
    check_backend(backend, jobs, ray_address, chunk_size)
    with contextlib.ExitStack() as stack:
        if journal is not None:
            stack.enter_context(journal_lock(journal))
        return _run_journaled(fn, tasks, specs, failed, journal, desc, unit, progress,
                              backend, jobs, ray_address, chunk_size, arrived)


def _run_journaled(fn: Callable[[Any], Any], tasks: Sequence[Any],
                   specs: Sequence[dict[str, Any]], failed: Callable[[int, str], dict[str, Any]],
                   journal: str | os.PathLike[str] | None, desc: str, unit: str,
                   progress: bool, backend: str, jobs: int | None, ray_address: str | None,
                   chunk_size: int | None, arrived: Callable[[int, Any], dict[str, Any]] | None
                   ) -> list[dict[str, Any]]:
    book = Journal(journal) if journal is not None else None
    rows: list[dict[str, Any] | None] = [
        book.get(s) if book is not None and s in book else None for s in specs]
    todo = [i for i, r in enumerate(rows) if r is None]
    with backend_session(backend if todo else "local", jobs, ray_address):
        _collect(fn, tasks, specs, todo, rows, failed, book, arrived,
                 progress_bar(len(todo), desc, unit, disable=not progress),
                 backend=backend, jobs=jobs, ray_address=ray_address, chunk_size=chunk_size)
    filled = [r for r in rows if r is not None]
    if len(filled) != len(rows):  # _collect fills every slot or raises
        raise RuntimeError("parallel_map: a result is missing")
    return filled


def _collect(fn: Callable[[Any], Any], tasks: Sequence[Any], specs: Sequence[dict[str, Any]],
             todo: list[int], rows: list[Any], failed: Callable[[int, str], dict[str, Any]],
             book: Journal | None, arrived: Callable[[int, Any], dict[str, Any]] | None,
             bar: Any, **execution: Any) -> None:
    """Run the ``todo`` tasks, fill their ``rows`` and record them (see :func:`run_journaled`)."""
    try:
        for k, result in run_tasks(fn, [tasks[i] for i in todo], **execution):
            i = todo[k]
            if isinstance(result, TaskError):
                row = failed(i, result.message)
            else:
                row = arrived(i, result) if arrived is not None else result
            rows[i] = row
            if book is not None and not getattr(result, "retry", False):
                book.add(specs[i], row)
            bar.update(1)
    finally:
        bar.close()
