"""Tests of armctl._io: atomic files and directories, modes, output-path checks, signals."""

import errno
import os
import signal
import stat
import subprocess
import sys
import textwrap
import threading

import pytest

from armctl import ArmParameters, _io
from armctl._io import Terminated, atomic_dir, atomic_open, check_output_path, current_umask


def _mode(path):
    return stat.S_IMODE(os.stat(path).st_mode)


def _dead_pid():
    """The pid of a process that has exited (for temporaries of a dead writer)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_failed_write_leaves_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "result.npz"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError, match="disk full"), atomic_open(target) as fh:
        fh.write(b"half")
        raise RuntimeError("disk full")
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["result.npz"]


def test_successful_write_replaces(tmp_path):
    target = tmp_path / "p.toml"
    with atomic_open(target, "w", encoding="utf-8") as fh:
        fh.write("k1 = 1.0\n")
    assert target.read_text(encoding="utf-8") == "k1 = 1.0\n"
    assert len(list(tmp_path.iterdir())) == 1


@pytest.mark.parametrize("umask", [0o022, 0o027, 0o002])
def test_new_file_and_directory_follow_the_umask(tmp_path, umask):
    old = os.umask(umask)
    try:
        assert current_umask() == umask
        ArmParameters.thesis().save(tmp_path / "p.toml")
        with atomic_dir(tmp_path / "rep") as d:
            (d / "x").write_text("1")
        (tmp_path / "touched").touch()          # what any other tool would give
        (tmp_path / "made").mkdir()
    finally:
        os.umask(old)
    assert _mode(tmp_path / "p.toml") == _mode(tmp_path / "touched") == 0o666 & ~umask
    assert _mode(tmp_path / "rep") == _mode(tmp_path / "made") == 0o777 & ~umask


def test_existing_file_keeps_its_mode(tmp_path):
    target = tmp_path / "p.toml"
    target.write_text("old")
    os.chmod(target, 0o640)
    ArmParameters.thesis().save(target)
    assert _mode(target) == 0o640
    assert ArmParameters.load(target) == ArmParameters.thesis()


@pytest.mark.parametrize("path, error, match", [
    ("", ValueError, "empty path"),
    (".", ValueError, "names a directory"),
    ("sub/", ValueError, "names a directory"),
    ("missing/o.toml", FileNotFoundError, "directory 'missing' does not exist"),
    ("afile/o.toml", NotADirectoryError, "'afile' is not a directory"),
    ("adir", IsADirectoryError, "'adir' is a directory"),
])
def test_check_output_path_names_the_path(tmp_path, monkeypatch, path, error, match):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    (tmp_path / "sub").mkdir()
    with pytest.raises(error, match=match) as info:
        check_output_path(path, "--out")
    assert "--out" in str(info.value)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["adir", "afile", "sub"]


def test_check_output_path_directory_mode(tmp_path):
    (tmp_path / "afile").write_text("x")
    with pytest.raises(NotADirectoryError, match="afile' exists and is not a directory"):
        check_output_path(tmp_path / "afile", "--out", directory=True)
    assert check_output_path(tmp_path / "new", directory=True) == tmp_path / "new"
    with pytest.raises(TypeError, match="--out must be a path"):
        check_output_path(None, "--out")


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere")
def test_unwritable_directory_is_refused(tmp_path):  # pragma: no cover - not run as root
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o555)
    with pytest.raises(PermissionError, match="not writable"):
        check_output_path(ro / "x.npz", "--out")


def test_save_to_empty_path_is_a_clear_error(tmp_path, monkeypatch):
    # save('') was EBUSY (renaming the temporary over '.')
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ValueError, match=r"empty path means '\.'"):
        ArmParameters.thesis().save("")
    assert list(tmp_path.iterdir()) == []


def test_write_error_names_the_target_not_the_temporary(tmp_path, monkeypatch):
    target = tmp_path / "x.toml"

    def failing_replace(src, dst):
        raise OSError(errno.EXDEV, "Invalid cross-device link", src)

    monkeypatch.setattr(_io.os, "replace", failing_replace)
    with pytest.raises(OSError) as info, atomic_open(target, "w") as fh:
        fh.write("x")
    assert info.value.filename == str(target)
    assert ".tmp" not in str(info.value) and "x.toml" in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_stale_temporaries_of_dead_writers_are_removed(tmp_path):
    dead = _dead_pid()
    stale_file = tmp_path / f".t.npz.{dead}.abcdefgh.tmp"
    stale_file.write_bytes(b"partial")
    live_file = tmp_path / f".t.npz.{os.getpid()}.abcdefgh.tmp"   # a live writer's
    live_file.write_bytes(b"in progress")
    other = tmp_path / f".u.npz.{dead}.abcdefgh.tmp"               # another target's
    other.write_bytes(b"x")
    stale_dir = tmp_path / f".rep.tmp-{dead}-abcdefgh"
    (stale_dir / "figures").mkdir(parents=True)
    with atomic_open(tmp_path / "t.npz") as fh:
        fh.write(b"new")
    with atomic_dir(tmp_path / "rep") as d:
        (d / "x").write_text("1")
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(["t.npz", live_file.name, other.name, "rep"])


def test_a_swap_interrupted_between_two_renames_is_repaired(tmp_path):
    # the state a crash leaves where RENAME_EXCHANGE is missing: the complete old
    # report moved aside, nothing at DIR yet
    old = tmp_path / f".rep.old-{_dead_pid()}-12345678"
    old.mkdir()
    (old / "results.json").write_text("old")
    with pytest.raises(RuntimeError), atomic_dir(tmp_path / "rep"):
        raise RuntimeError("fails before the swap")
    assert (tmp_path / "rep" / "results.json").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2", "two-renames"])
def test_directory_swap(tmp_path, monkeypatch, exchange):
    if not exchange:
        monkeypatch.setattr(_io, "_exchange", lambda a, b: False)
    elif not sys.platform.startswith("linux"):  # pragma: no cover
        pytest.skip("renameat2 is Linux's")
    target = tmp_path / "rep"
    with atomic_dir(target) as d:
        (d / "n").write_text("0")
    seen, stop = [], threading.Event()

    def reader():
        while not stop.is_set():
            try:
                seen.append((target / "n").read_text())
            except FileNotFoundError:
                seen.append(None)

    th = threading.Thread(target=reader)
    th.start()
    try:
        for i in range(1, 150):
            with atomic_dir(target) as d:
                (d / "n").write_text(str(i))
    finally:
        stop.set()
        th.join()
    assert (target / "n").read_text() == "149"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]
    assert len(seen) > 10
    if exchange:  # one renameat2: DIR always holds a complete directory
        assert None not in seen
    # (with two renames DIR can be missing for an instant: the fallback's limit,
    # repaired after a crash by test_a_swap_interrupted_between_two_renames_is_repaired)


def test_sigterm_during_a_write_leaves_no_temporary(tmp_path):
    script = textwrap.dedent(f"""
        import time
        from armctl._io import atomic_open
        with atomic_open({str(tmp_path / 't.npz')!r}) as fh:
            fh.write(b"partial")
            fh.flush()
            print("writing", flush=True)
            time.sleep(30)
    """)
    (tmp_path / "t.npz").write_bytes(b"old")
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    assert proc.stdout.readline().strip() == b"writing"
    assert len(list(tmp_path.glob(".t.npz.*.tmp"))) == 1
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=20)
    assert proc.returncode != 0 and b"Terminated" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.npz"]
    assert (tmp_path / "t.npz").read_bytes() == b"old"


def test_terminated_is_a_keyboard_interrupt():
    assert issubclass(Terminated, KeyboardInterrupt)


def test_a_symlinked_target_stays_a_link(tmp_path):
    real_file, real_dir = tmp_path / "real.toml", tmp_path / "real-rep"
    real_file.write_text("old")
    real_dir.mkdir()
    (tmp_path / "link.toml").symlink_to(real_file)
    (tmp_path / "link-rep").symlink_to(real_dir)
    ArmParameters.thesis().save(tmp_path / "link.toml")
    with atomic_dir(tmp_path / "link-rep") as d:
        (d / "x").write_text("new")
    assert (tmp_path / "link.toml").is_symlink() and (tmp_path / "link-rep").is_symlink()
    assert ArmParameters.load(real_file) == ArmParameters.thesis()
    assert (real_dir / "x").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link-rep", "link.toml", "real-rep",
                                                         "real.toml"]


def test_a_write_error_without_a_file_name_names_the_target(tmp_path):
    """``[Errno 28] No space left on device`` from a ``write`` names no file; the error
    that reaches the user names the target, and the target is left as it was."""
    target = tmp_path / "out.npz"
    target.write_bytes(b"old")
    with pytest.raises(OSError) as info:
        with atomic_open(target, "wb") as fh:
            fh.write(b"partial")
            raise OSError(errno.ENOSPC, "No space left on device")
    assert info.value.errno == errno.ENOSPC
    assert info.value.filename == str(target)
    assert str(target) in str(info.value)
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.npz"]
