"""Bad output paths: special files, symlinks to them, symlink loops, dangling links.

Every writer of armctl goes through ``armctl._io.check_output_path``: a device node, a
FIFO or a socket (directly or at the end of a symlink) is refused, never replaced; a
symlink loop is ELOOP; a dangling link is checked before any work, naming the option.
The cases create the special files in the test's temporary directory (``os.mknod``
of a character device needs root, as in the CI container; the FIFO cases do not).
"""

from __future__ import annotations

import os
import stat

from tests.bad_inputs import Bad, BadCli


def _params():
    from armctl import ArmParameters

    return ArmParameters.thesis()


def _chardev(tmp, name="fakenull"):
    path = tmp / name
    os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(1, 3))
    return path


def _fifo(tmp, name="fifo"):
    path = tmp / name
    os.mkfifo(path)
    return path


def _link(tmp, target, name="link"):
    path = tmp / name
    os.symlink(target, path)
    return path


def _still_special(path, test):
    """The special file is still there after the refusal."""
    assert test(os.lstat(path).st_mode), f"{path} was replaced"


def _save_params(make, test):
    def call(tmp):
        path = make(tmp)
        try:
            _params().save(path)
        finally:
            _still_special(os.path.realpath(path), test)
    return call


def _save_mc(tmp):
    from armctl import monte_carlo

    path = _chardev(tmp)
    try:
        monte_carlo(_params(), n=2).save(path)
    finally:
        _still_special(path, stat.S_ISCHR)


def _cli_special(tmp, argv_of):
    path = _chardev(tmp)
    return argv_of(str(path))


CASES = [
    # -- special files: refused with the path named, left in place ---------------------
    Bad("out-params-save-chardev", _save_params(_chardev, stat.S_ISCHR), FileExistsError,
        r"fakenull' is a character device, not a regular file", needs_tmp=True),
    Bad("out-params-save-fifo", _save_params(_fifo, stat.S_ISFIFO), FileExistsError,
        r"fifo' is a FIFO \(named pipe\), not a regular file", needs_tmp=True),
    Bad("out-params-save-symlink-to-chardev",
        _save_params(lambda t: _link(t, _chardev(t)), stat.S_ISCHR), FileExistsError,
        r"link' \(a symlink to '.*fakenull'\) is a character device", needs_tmp=True),
    Bad("out-mc-save-chardev", _save_mc, FileExistsError, r"fakenull' is a character device",
        needs_tmp=True),
    Bad("out-params-save-symlink-loop",
        lambda tmp: _params().save(_link(tmp, "loop", name="loop")), OSError,
        r"loop'.*symlink loop", needs_tmp=True),
    Bad("out-params-save-dangling-link-no-dir",
        lambda tmp: _params().save(_link(tmp, "nodir/p.toml")), FileNotFoundError,
        r"link' \(a symlink to '.*nodir/p\.toml'\): directory '.*nodir' does not exist",
        needs_tmp=True),
    BadCli("cli-optimize-out-chardev",
           lambda tmp: _cli_special(tmp, lambda p: ["optimize", "--maxiter", "1", "--out", p]),
           1, r"--out '.*fakenull' is a character device"),
    BadCli("cli-montecarlo-out-chardev",
           lambda tmp: _cli_special(tmp, lambda p: ["montecarlo", "--patients", "2", "--out",
                                                    p]),
           1, r"--out '.*fakenull' is a character device"),
    BadCli("cli-track-save-fifo",
           lambda tmp: ["track", "--save", str(_fifo(tmp))], 1,
           r"--save '.*fifo' is a FIFO"),
    BadCli("cli-report-out-chardev",
           lambda tmp: _cli_special(tmp, lambda p: ["report", "--out", p]), 1,
           r"--out '.*fakenull' exists and is not a directory"),
    # -- a dangling link or a bad --plot is found before the run, naming the option ----
    BadCli("cli-montecarlo-out-dangling",
           lambda tmp: ["montecarlo", "--patients", "2", "--out",
                        str(_link(tmp, "nodir/r.npz", name="dangling.npz"))], 1,
           r"--out '.*dangling\.npz' \(a symlink to .*nodir/r\.npz'\): directory"),
    BadCli("cli-track-save-dangling",
           lambda tmp: ["track", "--save", str(_link(tmp, "nodir/r.npz", name="d.npz"))], 1,
           r"--save '.*d\.npz' \(a symlink to .*\): directory .*nodir' does not exist"),
    BadCli("cli-track-plot-bad-extension", lambda tmp: ["track", "--plot", str(tmp / "f.xyz")],
           1, r"--plot '.*f\.xyz': unknown figure format '\.xyz'"),
    BadCli("cli-track-plot-missing-dir", ["track", "--plot", "nodir/f.png"], 1,
           r"--plot 'nodir/f\.png': directory 'nodir' does not exist"),
    BadCli("cli-controllers-plot-bad-extension",
           lambda tmp: ["controllers", "--plot", str(tmp / "f")], 1,
           r"--plot '.*f': no suffix"),
]

# -- too large to hold: refused before allocating, one line, exit 1 --------------------
CASES += [
    BadCli("cli-montecarlo-patients-too-many",
           ["montecarlo", "--patients", "300000000", "--t-final", "0.1"], 1,
           r"n=300000000 patients .*needs 10\d\.\d+ GiB of memory, .* GiB available"),
    BadCli("cli-sensitivity-n-too-large",
           ["sensitivity", "--n", "1073741824", "--outputs", "equilibrium"], 1,
           r"n=1073741824 \(a Saltelli sample .*\): needs \d+ GiB of memory"),
]
