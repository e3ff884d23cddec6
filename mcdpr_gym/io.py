"""Small file helpers: atomic writes (text, JSON, any file) and JSON reads with errors that
name the file."""

from __future__ import annotations

import contextlib
import json
import math
import os
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def _clean(obj: Any) -> Any:
    """Replace non-finite floats by None so that the file is strict JSON."""
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    return obj


def _sync(fd: int) -> None:
    """``fsync`` a regular file (a device or a pipe cannot be synced)."""
    if stat.S_ISREG(os.fstat(fd).st_mode):
        os.fsync(fd)


def check_folder_name(path: str | os.PathLike[str], flag: str) -> Path:
    """``path`` as a folder name that :func:`check_writable_dir` could make, checked without
    creating anything: not an existing file, not a link to nothing; ``ValueError`` naming
    ``flag`` otherwise."""
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise ValueError(f"{flag} {path}: exists and is not a folder")
    if out.is_symlink() and not out.exists():
        raise ValueError(f"{flag} {path}: is a symbolic link to a missing folder "
                         f"({os.readlink(out)}); remove the link or give another name")
    return out


def check_writable_dir(path: str | os.PathLike[str], flag: str) -> Path:
    """``path`` as a folder that exists (created if needed) and can be written to, checked
    before any long run; ``ValueError`` naming ``flag`` otherwise."""
    out = check_folder_name(path, flag)
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".mcdpr-write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as exc:
        raise ValueError(f"{flag} {path}: cannot write there ({exc.strerror or exc})") from None
    return out


def _real_target(path: Path, flag: str) -> Path:
    """The file that writing ``path`` writes: the path with symbolic links resolved;
    ``ValueError`` (naming ``flag``) for a link to nothing, which would create a file wherever
    it points."""
    real = Path(os.path.realpath(path))
    if path.is_symlink() and not os.path.lexists(real):
        raise ValueError(f"{flag + ' ' if flag else ''}{path}: is a symbolic link to a missing "
                         f"file ({os.readlink(path)}); remove the link or give another name")
    return real


def _check_file_name(path: str | os.PathLike[str], flag: str) -> None:
    """``ValueError`` (naming ``flag``) for a name that ends with a separator: it names a
    folder, and ``pathlib`` would drop the slash and write a file of that name."""
    text = os.fspath(path)
    if text.endswith(("/", os.sep)):
        raise ValueError(f"{flag + ' ' if flag else ''}{text}: ends with '/', so it names a "
                         "folder; expected a file name")


def check_distinct(out: str | os.PathLike[str], source: str | os.PathLike[str] | None,
                   flag: str) -> None:
    """``ValueError`` (naming ``flag``) when the output ``out`` is the input file ``source``
    (the same file, links followed): writing it would destroy the input."""
    if source is None or not os.path.exists(out) or not os.path.exists(source):
        return
    if os.path.samefile(out, source):
        raise ValueError(f"{flag} {out}: is the input file {source}; writing it would destroy "
                         "the input, give another name")


def check_output_name(path: str | os.PathLike[str], flag: str) -> Path:
    """The file that writing ``path`` would write (links followed), checked without creating
    anything: a file name (no trailing ``/``), not a folder, not a link to nothing;
    ``ValueError`` naming ``flag`` otherwise (:func:`check_output_file` checks the folder
    too)."""
    _check_file_name(path, flag)
    real = _real_target(Path(path), flag)
    if real.is_dir():
        raise ValueError(f"{flag + ' ' if flag else ''}{path}: is a folder, expected a file name")
    return real


def check_output_file(path: str | os.PathLike[str], flag: str) -> Path:
    """``path`` as a file that can be written, checked before any long run: not a folder, in a
    folder that exists (created if needed) and is writable, or an existing device or pipe that
    is writable (written in place, see :func:`atomic_target`). Symbolic links are followed;
    a dangling one is refused. ``ValueError`` naming ``flag`` otherwise."""
    out = Path(path)
    real = check_output_name(path, flag)
    if real.exists() and not real.is_file():
        if not os.access(real, os.W_OK):
            raise ValueError(f"{flag} {path}: cannot write there (permission denied)")
        return out
    try:
        check_writable_dir(real.parent, "its folder")
    except ValueError as exc:  # the user's path first, then the folder that fails
        raise ValueError(f"{flag} {path}: {exc}") from None
    return out


@contextlib.contextmanager
def atomic_target(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary path next to ``path`` to write; on success it replaces ``path`` (with the
    permissions a new file gets under the umask), on any error it is removed. A crash leaves
    either the old file or the new one, never half a file.

    A symbolic link is written through (its target is replaced, the link stays); a dangling
    one raises ``ValueError`` (its target could be anywhere); a device or a pipe
    (``/dev/null``, ``/dev/stdout``) is written in place, since it cannot be replaced; a folder
    raises ``ValueError``.
    """
    real = check_output_name(path, "")
    if real.exists() and not real.is_file():
        yield real
        return
    real.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{real.name}.", suffix=".tmp", dir=real.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)
        os.replace(tmp, real)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically (:func:`atomic_target`)."""
    with atomic_target(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as fh:
        fh.write(text)
        fh.flush()
        _sync(fh.fileno())
    return Path(path)


def file_digest(path: str | os.PathLike[str]) -> str:
    """The first 16 hex digits of the SHA-256 of a file's bytes (``ValueError`` naming the file
    when it cannot be read): the identity of a model file in a resume journal."""
    import hashlib

    h = hashlib.sha256()
    try:
        with open(path, "rb") as fh:
            for block in iter(lambda: fh.read(1 << 20), b""):
                h.update(block)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read ({exc.strerror or exc})") from None
    return h.hexdigest()[:16]


def write_npz_atomic(path: str | os.PathLike[str], arrays: dict[str, Any]) -> Path:
    """Write ``arrays`` (name → array) as a compressed ``.npz`` file, atomically."""
    import numpy as np

    with atomic_target(path) as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, **arrays)
        fh.flush()
        _sync(fh.fileno())
    return Path(path)


def write_json_atomic(path: str | os.PathLike[str], obj: Any) -> Path:
    """Write ``obj`` as strict JSON to ``path`` atomically (non-finite floats become null)."""
    return write_text_atomic(path, json.dumps(_clean(obj), indent=1, allow_nan=False) + "\n")


MAX_JSON_BYTES = 64 * 2**20  # largest JSON file read (docs/model.md, "Limits")


def _no_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a JSON number")


def read_text(path: str | os.PathLike[str], max_bytes: int = MAX_JSON_BYTES) -> str:
    """The UTF-8 text of a file of at most ``max_bytes``; ``ValueError`` naming the file when it
    is missing, a folder, too large (``/dev/zero`` is refused, not read) or not UTF-8."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:  # bounded: also /dev/zero or a huge file
            data = fh.read(max_bytes + 1)
    except OSError as exc:
        raise ValueError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if len(data) > max_bytes:
        raise ValueError(f"{path}: larger than the limit of {max_bytes // 2**20} MiB")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{path}: not UTF-8 text (byte {exc.start})") from None


def read_json(path: str | os.PathLike[str], max_bytes: int = MAX_JSON_BYTES) -> Any:
    """Read a strict JSON file of at most ``max_bytes`` (UTF-8; no NaN or Infinity);
    ``ValueError`` naming the file when it is missing, too large, not UTF-8, not JSON or nested
    too deeply."""
    path = Path(path)
    text = read_text(path, max_bytes)
    try:
        return json.loads(text, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    except RecursionError:
        raise ValueError(f"{path}: not valid JSON (nested too deeply)") from None
    except ValueError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
