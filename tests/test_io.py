"""File helpers: atomic writes through symbolic links, in place on devices and pipes, never
over a folder; output paths checked before a long run (issue 18, items 7 and 8)."""

from __future__ import annotations

import os
import stat
import threading

import numpy as np
import pytest

from mcdpr_gym.io import (
    check_distinct,
    check_output_file,
    check_writable_dir,
    write_json_atomic,
    write_npz_atomic,
    write_text_atomic,
)


@pytest.mark.parametrize("write", [
    lambda p: write_text_atomic(p, "new"),
    lambda p: write_json_atomic(p, {"new": 1}),
    lambda p: write_npz_atomic(p, {"new": np.zeros(2)}),
])
def test_a_symlink_is_written_through(tmp_path, write):
    real = tmp_path / "data" / "real"
    real.parent.mkdir()
    real.write_text("old")
    link = tmp_path / "link"
    link.symlink_to(real)
    write(link)
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert real.read_bytes() != b"old"
    assert sorted(p.name for p in real.parent.iterdir()) == ["real"]  # no temporary left


def test_a_pipe_is_written_in_place(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    got: list[bytes] = []
    reader = threading.Thread(target=lambda: got.append(fifo.read_bytes()))
    reader.start()
    write_json_atomic(fifo, {"a": 1})
    reader.join(timeout=10)
    assert stat.S_ISFIFO(os.lstat(fifo).st_mode)  # still the pipe, not a plain file
    assert got == [b'{\n "a": 1\n}\n']


def test_a_device_stays_a_device(tmp_path):
    # a null device of our own: a broken write must not be able to replace the real /dev/null
    null = tmp_path / "null"
    try:
        os.mknod(null, stat.S_IFCHR | 0o666, os.makedev(1, 3))
    except PermissionError:
        pytest.skip("creating a device node needs root")
    write_text_atomic(null, "nothing")
    assert stat.S_ISCHR(os.lstat(null).st_mode)
    assert check_output_file(null, "--out") == null
    assert check_output_file("/dev/null", "--out").name == "null"  # a check only, no write


def test_a_folder_is_never_replaced(tmp_path):
    (tmp_path / "d").mkdir()
    with pytest.raises(ValueError, match="is a folder"):
        write_text_atomic(tmp_path / "d", "x")
    assert (tmp_path / "d").is_dir()


def test_output_checks_name_the_flag_and_the_problem(tmp_path):
    (tmp_path / "f").write_text("")
    (tmp_path / "d").mkdir()
    with pytest.raises(ValueError, match=r"--out .*: is a folder"):
        check_output_file(tmp_path / "d", "--out")
    with pytest.raises(ValueError, match=r"--out .*: exists and is not a folder"):
        check_output_file(tmp_path / "f" / "plan.json", "--out")
    with pytest.raises(ValueError, match=r"^--out .*f/plan\.json: its folder .*f: exists and is"):
        check_output_file(tmp_path / "f" / "plan.json", "--out")  # the path as given, first
    with pytest.raises(ValueError, match=r"--out .*: exists and is not a folder"):
        check_writable_dir(tmp_path / "f", "--out")
    assert check_output_file(tmp_path / "new" / "plan.json", "--out")  # the parent is made
    assert (tmp_path / "new").is_dir()


def test_a_name_ending_in_a_slash_is_a_folder_and_nothing_is_written(tmp_path):
    """``pathlib`` drops a trailing slash: ``plan/`` would have become a file ``plan``."""
    name = f"{tmp_path / 'plan'}/"
    with pytest.raises(ValueError, match=r"^--out .*plan/: ends with '/', so it names a folder"):
        check_output_file(name, "--out")
    with pytest.raises(ValueError, match="ends with '/'"):
        write_text_atomic(name, "x")
    assert not (tmp_path / "plan").exists()


def test_a_dangling_symlink_as_a_folder_is_named_as_such(tmp_path):
    os.symlink(tmp_path / "nowhere", tmp_path / "figs")
    with pytest.raises(ValueError, match=r"^--out .*figs: is a symbolic link to a missing "
                                         r"folder \(.*nowhere\)"):
        check_writable_dir(tmp_path / "figs", "--out")
    assert not (tmp_path / "nowhere").exists()


def test_an_output_that_is_the_input_is_refused(tmp_path):
    src = tmp_path / "scenario.json"
    src.write_text("{}")
    os.symlink(src, tmp_path / "link.json")
    for out in (src, tmp_path / "link.json", tmp_path / "." / "scenario.json"):
        with pytest.raises(ValueError, match=r"^--out .*: is the input file"):
            check_distinct(out, src, "--out")
    check_distinct(tmp_path / "other.json", src, "--out")  # a new file
    check_distinct(src, None, "--out")  # no input file
    assert src.read_text() == "{}"


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes into read-only folders")
def test_a_read_only_folder_is_refused(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        with pytest.raises(ValueError, match="cannot write there"):
            check_output_file(ro / "plan.json", "--out")
    finally:
        ro.chmod(0o700)


@pytest.mark.parametrize("write", [
    lambda p: write_text_atomic(p, "new"),
    lambda p: write_npz_atomic(p, {"new": np.zeros(2)}),
    lambda p: check_output_file(p, "--out"),
])
def test_a_dangling_symlink_is_refused_and_nothing_is_created(tmp_path, write):
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    link = tmp_path / "out.json"
    link.symlink_to(elsewhere / "target.json")
    with pytest.raises(ValueError, match=r"out\.json: is a symbolic link to a missing file"):
        write(link)
    assert link.is_symlink() and list(elsewhere.iterdir()) == []
