"""Safe output files: atomic writes, output-path checks, signals, the JSON cleaner.

Every file armctl writes goes through this module:

* :func:`check_output_path` -- called by the commands *before* any computation,
  so that a long run never ends in "directory does not exist";
* :func:`atomic_open` -- a file is written to a hidden temporary sibling and
  renamed over the target, so a reader sees the old file or the complete new
  one, never a half-written one; the new file follows the user's umask (an
  existing file keeps its mode);
* :func:`atomic_dir` -- the same for a whole directory (the report): the new
  directory is swapped in with one ``renameat2(RENAME_EXCHANGE)`` where the
  kernel offers it, so at every instant the target holds the complete old or the
  complete new directory;
* :func:`sigterm_as_interrupt` -- while a write is in progress, SIGTERM raises
  :class:`Terminated` (a ``KeyboardInterrupt``) instead of killing the process
  on the spot, so the temporary file is removed;
* stale temporaries of our own naming (left by a SIGKILL or a power cut) are
  removed on the next write to the same target, once their writer is dead.

Temporary names: ``.<name>.<pid>.<random>.tmp`` for files,
``.<name>.tmp-<pid>-<random>`` and ``.<name>.old-<pid>-<random>`` for
directories (``pid`` is the writer's process id, so a live writer's files are
never touched).
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import json
import os
import re
import shutil
import signal
import stat
import sys
import tempfile
import threading
from pathlib import Path

__all__ = ["Terminated", "atomic_dir", "atomic_open", "check_output_path", "current_umask",
           "end_startup_interrupts", "JsonResult", "jsonable", "read_toml",
           "sigterm_as_interrupt", "startup_interrupts"]


class Terminated(KeyboardInterrupt):
    """SIGTERM, delivered as an exception so that ``finally`` blocks run.

    A subclass of ``KeyboardInterrupt``: code that cleans up on Ctrl-C cleans up
    on SIGTERM too. The CLI exits 143 (128 + 15) on it.
    """


def _raise_terminated(signum, frame):
    raise Terminated(f"terminated by signal {signum}")


@contextlib.contextmanager
def sigterm_as_interrupt():
    """While inside, SIGTERM raises :class:`Terminated` in the main thread.

    Only when SIGTERM has its default action (a caller's own handler is left
    alone) and only in the main thread (Python delivers signals there); elsewhere
    this does nothing.
    """
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGTERM) is not signal.SIG_DFL):
        yield
        return
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextlib.contextmanager
def signals_deferred():
    """Block SIGINT/SIGTERM for a short cleanup; a pending one is delivered after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    sigs = {signal.SIGINT, signal.SIGTERM}
    old = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old)


def forked_child_signals() -> None:
    """In a forked child: ignore SIGINT, default SIGTERM, then unblock both.

    The parent forks inside :func:`signals_deferred`, so a Ctrl-C that reaches
    the process group during the fork stays pending in the parent (and is
    handled there) instead of raising KeyboardInterrupt in the child before it
    could ignore it — in ``threading``'s after-fork hook, say, which prints
    "Exception ignored in: ..." (a signal pending in the child is discarded
    when its action becomes SIG_IGN).
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})


def _startup_interrupt(signum, frame):
    os.write(2, b"armctl: interrupted\n")
    os._exit(130)


def startup_interrupts() -> None:
    """In the ``armctl`` command, Ctrl-C before ``main()`` runs exits 130 with one line.

    Called first thing by ``armctl/__init__.py``: while the package and its
    dependencies are imported (before :func:`armctl.cli.main` can catch a
    ``KeyboardInterrupt``), SIGINT prints ``armctl: interrupted`` and exits
    130 at once (nothing has been written yet). Only in the console script
    (``sys.argv[0]`` named ``armctl``) with Python's default handler in place:
    importing armctl as a library changes nothing. :func:`end_startup_interrupts`
    restores the default handler.
    """
    if (os.path.basename(sys.argv[0]) if sys.argv else "") != "armctl":
        return
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _startup_interrupt)


def end_startup_interrupts() -> None:
    """Put back Python's SIGINT handler if :func:`startup_interrupts` replaced it."""
    if (threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is _startup_interrupt):
        signal.signal(signal.SIGINT, signal.default_int_handler)


def current_umask() -> int:
    """The process's umask, read without changing it where ``/proc`` allows."""
    with contextlib.suppress(OSError, ValueError):
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    mask = os.umask(0o022)  # racy with other threads, hence the /proc path first
    os.umask(mask)
    return mask


def _raw_path(path, what) -> str:
    if isinstance(path, (str, bytes, os.PathLike)):
        raw = os.fsdecode(os.fspath(path))
    else:
        raise TypeError(f"{what} must be a path (str or os.PathLike), got "
                        f"{type(path).__name__} {path!r}")
    if not raw.strip():
        raise ValueError(f"{what}: empty path {raw!r}; give a file name")
    if "\x00" in raw:
        raise ValueError(f"{what}: path {raw!r} contains a NUL character")
    return raw


def check_output_path(path, what: str = "path", *, directory: bool = False) -> Path:
    """Check, before computing anything, that ``path`` can be written.

    Parameters
    ----------
    path : str or path-like
        The file (or, with ``directory=True``, the directory) to be written.
    what : str, default "path"
        How the caller names the argument in messages (``"--out"``, ``"path"``).
    directory : bool, default False
        ``path`` is a directory that will be replaced as a whole (the report).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ValueError
        The path is empty or names no file (``''``, ``'.'``, ``'dir/'``).
    TypeError
        ``path`` is not a path.
    FileNotFoundError, NotADirectoryError
        Its parent directory does not exist, or is not a directory.
    IsADirectoryError
        A file is expected and ``path`` is an existing directory.
    NotADirectoryError
        A directory is expected and ``path`` is an existing file.
    FileExistsError
        ``path`` (or the end of its symlinks) is a special file: a device node,
        a FIFO or a socket, which armctl never replaces.
    PermissionError
        The parent directory is not writable.
    OSError
        ``ELOOP``: ``path`` is a symlink loop.

    A symlink is followed: the checks apply to the file it points to (a
    dangling link's target directory must exist). Every message names
    ``what`` and the path.

    Examples
    --------
    >>> check_output_path("no-such-dir/o.toml", "--out")
    Traceback (most recent call last):
    ...
    FileNotFoundError: --out 'no-such-dir/o.toml': directory 'no-such-dir' does not exist
    """
    raw = _raw_path(path, what)
    p = Path(raw)
    if not directory and (raw.endswith(("/", os.sep)) or p.name in ("", ".", "..")):
        also = " (an empty path means '.')" if raw == "." else ""
        raise ValueError(f"{what}: {raw!r}{also} names a directory, not a file")
    if directory and p.name in ("", ".", ".."):
        raise ValueError(f"{what}: {raw!r} must name a directory of its own (e.g. 'report')")
    target = _symlink_target(p, raw, what)
    shown = repr(raw) if target == p else f"{raw!r} (a symlink to {str(target)!r})"
    parent = target.parent
    if not parent.exists():
        raise FileNotFoundError(f"{what} {shown}: directory {str(parent)!r} does not exist")
    if not parent.is_dir():
        raise NotADirectoryError(f"{what} {shown}: {str(parent)!r} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise PermissionError(f"{what} {shown}: directory {str(parent)!r} is not writable")
    try:
        mode = os.stat(target).st_mode
    except FileNotFoundError:
        return p
    if directory:
        if not stat.S_ISDIR(mode):
            raise NotADirectoryError(f"{what} {shown} exists and is not a directory")
    elif stat.S_ISDIR(mode):
        raise IsADirectoryError(f"{what} {shown} is a directory; give a file name")
    elif not stat.S_ISREG(mode):
        raise FileExistsError(f"{what} {shown} is {_kind(mode)}, not a regular file; armctl "
                              f"never replaces a special file: give another path")
    return p


def _kind(mode: int) -> str:
    for test, name in ((stat.S_ISCHR, "a character device"), (stat.S_ISBLK, "a block device"),
                       (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return name
    return "a special file"


def _symlink_target(p: Path, raw: str, what: str) -> Path:
    """The path a write to ``p`` reaches: ``p`` itself, or the end of its symlinks.

    A symlink loop is an ``OSError`` (``ELOOP``) naming ``what``; a dangling
    link's target is returned (its directory is checked by the caller).
    """
    if not p.is_symlink():
        return p
    try:
        os.stat(p)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise OSError(errno.ELOOP, f"{what} {raw!r}: too many levels of symbolic links "
                                       f"(a symlink loop)", raw) from None
    return Path(os.path.realpath(p))


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True
    return True


def _stale_entries(parent: Path, name: str, kinds: tuple[str, ...]):
    """(path, kind) of temporaries of our naming for target ``name`` whose writer is dead."""
    esc = re.escape(name)
    patterns = {
        "file": re.compile(rf"^\.{esc}\.(?P<pid>\d+)\.[a-z0-9_]+\.tmp$"),
        "tmp": re.compile(rf"^\.{esc}\.tmp-(?P<pid>\d+)-[A-Za-z0-9_]+$"),
        "old": re.compile(rf"^\.{esc}\.old-(?P<pid>\d+)-[A-Za-z0-9_]+$"),
    }
    try:
        entries = list(os.scandir(parent))
    except OSError:
        return
    for entry in entries:
        for kind in kinds:
            m = patterns[kind].match(entry.name)
            if m and not _pid_alive(int(m["pid"])):
                yield Path(entry.path), kind
                break


def _remove(path: Path) -> None:
    with contextlib.suppress(OSError):
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path, ignore_errors=True)
        else:
            path.unlink()


def _clean_stale_files(path: Path) -> None:
    for stale, _ in _stale_entries(path.parent, path.name, ("file",)):
        _remove(stale)


def _clean_stale_dirs(path: Path) -> None:
    """Remove dead writers' temporaries of directory ``path``; restore a lost ``path``.

    Where the swap had to be two renames (no ``RENAME_EXCHANGE``) and the writer
    died between them, ``path`` is missing and the complete old directory is in
    ``.<name>.old-<pid>-*``: it is put back.
    """
    stale = list(_stale_entries(path.parent, path.name, ("tmp", "old")))
    for entry, kind in stale:
        if kind == "old" and not os.path.lexists(path):
            with contextlib.suppress(OSError):
                os.rename(entry, path)
                continue
        _remove(entry)


def _rewrite_error(exc: OSError, tmp: str, target: Path) -> OSError:
    """The same error naming ``target`` instead of our temporary name, or naming it at all
    (a failed ``write`` or ``close``, ``[Errno 28] No space left on device``, names no file)."""
    if exc.filename is None or exc.filename in (tmp, os.fsencode(tmp)) or \
            exc.filename2 in (tmp, os.fsencode(tmp)):
        new = type(exc)(exc.errno, exc.strerror, str(target))
        return new
    return exc


def _through_symlink(path: Path) -> Path:
    """The file a symlink points to (written in place of the link, which stays a link)."""
    if path.is_symlink():
        return Path(os.path.realpath(path))
    return path


def _target_mode(path: Path, default: int) -> int:
    try:
        return stat.S_IMODE(os.stat(path).st_mode)
    except OSError:
        return default & ~current_umask()


@contextlib.contextmanager
def atomic_open(path, mode: str = "wb", **kwargs):
    """Open a temporary file beside ``path``; rename it over ``path`` on success.

    A reader never sees a half-written file: on any exception (SIGTERM
    included, see :func:`sigterm_as_interrupt`) the temporary file is removed
    and ``path`` is left as it was. The new file gets mode ``0o666 & ~umask``
    (an existing file keeps its mode); a symlink is followed (its target is
    replaced, the link stays). Errors name ``path``, not the temporary;
    temporaries of dead writers to the same ``path`` are removed.

    Raises
    ------
    ValueError, OSError
        As :func:`check_output_path` (empty path, missing directory, ...), or
        the write's own error naming ``path``.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "x.txt"
    >>> with atomic_open(target, "w") as fh:
    ...     _ = fh.write("done")
    >>> target.read_text()
    'done'
    """
    path = _through_symlink(check_output_path(path, "path"))
    parent = path.parent
    _clean_stale_files(path)
    file_mode = _target_mode(path, 0o666)
    with sigterm_as_interrupt():
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp",
                                       dir=parent)
        except OSError as exc:
            raise type(exc)(exc.errno, exc.strerror, str(path)) from None
        try:
            os.fchmod(fd, file_mode)
            with os.fdopen(fd, mode, **kwargs) as fh:
                yield fh
            os.replace(tmp, path)
        except OSError as exc:
            with signals_deferred(), contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            new = _rewrite_error(exc, tmp, path)
            if new is exc:
                raise
            raise new from None
        except BaseException:
            with signals_deferred(), contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise


# ---------------------------------------------------------------------------
# directories
# ---------------------------------------------------------------------------

_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


def _exchange(a: Path, b: Path) -> bool:
    """Swap ``a`` and ``b`` in one ``renameat2(RENAME_EXCHANGE)``; False if unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p,
                   ctypes.c_uint]
    fn.restype = ctypes.c_int
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP, errno.EOPNOTSUPP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _swap_in(tmp: Path, path: Path) -> None:
    """Make the directory ``tmp`` appear at ``path``; remove the old ``path``."""
    if not os.path.lexists(path):
        os.rename(tmp, path)
        return
    if _exchange(tmp, path):
        # tmp now holds the old directory
        shutil.rmtree(tmp, ignore_errors=True)
        return
    # Fallback (no RENAME_EXCHANGE): two renames. A crash between them leaves the
    # complete old directory in .<name>.old-<pid>-*, which the next write restores.
    old = path.parent / f".{path.name}.old-{os.getpid()}-{os.urandom(4).hex()}"
    os.rename(path, old)
    try:
        os.rename(tmp, path)
    except BaseException:
        os.rename(old, path)
        raise
    shutil.rmtree(old, ignore_errors=True)


@contextlib.contextmanager
def atomic_dir(path, what: str = "out"):
    """Yield an empty temporary directory; swap it in at ``path`` on success.

    At every instant ``path`` holds the complete old directory or the complete
    new one: the swap is one ``renameat2(RENAME_EXCHANGE)`` on Linux (two
    renames elsewhere, where a crash between them is repaired by the next
    write). On an exception (SIGTERM included) the temporary directory is
    removed and ``path`` is untouched. The new directory gets mode
    ``0o777 & ~umask`` (an existing one keeps its mode); a symlink is followed;
    temporaries of dead writers of ``path`` are removed first.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> target = pathlib.Path(tempfile.mkdtemp()) / "rep"
    >>> with atomic_dir(target) as d:
    ...     _ = (d / "a.txt").write_text("new")
    >>> sorted(x.name for x in target.iterdir())
    ['a.txt']
    """
    path = _through_symlink(check_output_path(path, what, directory=True))
    _clean_stale_dirs(path)
    dir_mode = _target_mode(path, 0o777)
    with sigterm_as_interrupt():
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.tmp-{os.getpid()}-",
                                    dir=path.parent))
        try:
            os.chmod(tmp, dir_mode)  # mkdtemp makes it private
            yield tmp
            _swap_in(tmp, path)
        except BaseException:
            with signals_deferred():
                shutil.rmtree(tmp, ignore_errors=True)
            raise


# ---------------------------------------------------------------------------
# TOML
# ---------------------------------------------------------------------------

def read_toml(path, label: str) -> dict:
    """The TOML document in ``path``; a content error is a ValueError starting with ``label``.

    The one reader of armctl's TOML files (parameters, requirement sets). The
    file must be UTF-8; a leading byte-order mark (as some Windows editors
    write) is accepted and ignored. A file that cannot be read raises the
    ``OSError`` of the system (it names the file); a directory is a ValueError.

    >>> read_toml("no-such.toml", "requirement file 'no-such.toml'")
    Traceback (most recent call last):
    ...
    FileNotFoundError: [Errno 2] No such file or directory: 'no-such.toml'
    """
    try:
        import tomllib
    except ImportError:  # Python < 3.11
        import tomli as tomllib
    path = Path(_raw_path(path, label))
    if path.is_dir():
        raise ValueError(f"{label}: is a directory, not a TOML file")
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ValueError(f"{label}: not a UTF-8 text file (byte {exc.start}: {exc.reason})"
                         ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{label}: not valid TOML: {exc}") from None


# ---------------------------------------------------------------------------
# JSON
# ---------------------------------------------------------------------------

def jsonable(x):
    """JSON-ready copy of ``x``: numpy scalars and arrays to Python, non-finite floats to None.

    The one JSON cleaner of the package: every ``to_dict``/``to_json``/``--json``
    output goes through it, so what armctl prints is strict JSON (no bare ``NaN``).
    Where a value was not finite, the caller adds a flag beside it.

    >>> import numpy as np
    >>> jsonable({"a": np.float64(1.5), "b": [np.inf, np.int64(2)], "c": np.bool_(True)})
    {'a': 1.5, 'b': [None, 2], 'c': True}
    """
    import math

    import numpy as np

    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.bool_, bool)):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (float, np.floating)):
        x = float(x)
        return x if math.isfinite(x) else None
    return x


class JsonResult:
    """``to_json`` and ``save`` of a result whose ``to_dict()`` is JSON-ready (:func:`jsonable`)."""

    def to_json(self, indent: int | None = 2) -> str:
        """:meth:`to_dict` as strict JSON (a non-finite number is written as null)."""
        return json.dumps(self.to_dict(), indent=indent, allow_nan=False)

    def save(self, path) -> Path:
        """Write :meth:`to_json` to ``path`` atomically; return the path."""
        path = Path(path)
        with atomic_open(path, "w", encoding="utf-8") as fh:
            fh.write(self.to_json())
        return path
