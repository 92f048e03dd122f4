"""Signals and exit statuses of the ``armctl`` command line."""

import contextlib
import signal

import pytest

from armctl import cli
from armctl.cli import EXIT_CODES, EXIT_SIGINT, EXIT_SIGTERM, main


def _with_command(monkeypatch, func):
    """Make ``armctl info`` run ``func`` (a stand-in for a long computation)."""
    import armctl.cli.info as info

    def register(sub):
        parser = sub.add_parser("info")
        parser.set_defaults(func=lambda args: func())

    monkeypatch.setattr(info, "register", register)


@pytest.mark.parametrize("exc, code, word", [
    (KeyboardInterrupt, EXIT_SIGINT, "interrupted"),
    (cli.Terminated, EXIT_SIGTERM, "terminated"),
])
def test_interrupt_prints_one_line_and_exits_with_its_code(monkeypatch, capsys, exc, code,
                                                           word):
    def long_run():
        raise exc()

    _with_command(monkeypatch, long_run)
    assert main(["info"]) == code
    err = capsys.readouterr().err
    assert err == f"armctl info: {word}{' (SIGTERM)' if code == EXIT_SIGTERM else ''}\n"


def test_sigterm_in_process_is_turned_into_exit_143(monkeypatch, capsys):
    import os

    def long_run():
        os.kill(os.getpid(), signal.SIGTERM)
        raise AssertionError("SIGTERM did not interrupt")  # pragma: no cover

    _with_command(monkeypatch, long_run)
    before = signal.getsignal(signal.SIGTERM)
    assert main(["info"]) == EXIT_SIGTERM
    assert signal.getsignal(signal.SIGTERM) is before   # the handler is restored
    assert "terminated" in capsys.readouterr().err


def test_exit_codes_are_distinct_and_documented():
    assert len(set(EXIT_CODES)) == len(EXIT_CODES) == 8
    assert {cli.EXIT_OK, cli.EXIT_ERROR, cli.EXIT_USAGE, cli.EXIT_NOT_MET, cli.EXIT_UNSTABLE,
            cli.EXIT_INCOMPLETE, EXIT_SIGINT, EXIT_SIGTERM} == set(EXIT_CODES)
    assert (EXIT_SIGINT, EXIT_SIGTERM) == (128 + signal.SIGINT, 128 + signal.SIGTERM)
    doc = cli.__doc__
    for code in EXIT_CODES:
        assert f" {code} " in doc


# ---------------------------------------------------------------------------
# SIGTERM and SIGKILL of real runs (issue 10 items 12-14)
# ---------------------------------------------------------------------------

import os  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402

from armctl._io import atomic_dir, atomic_open  # noqa: E402

OLD = b"old content, must survive"


def _group(pgid):
    """Live (non-zombie) processes of process group ``pgid``, from /proc."""
    pids = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat", encoding="ascii", errors="replace") as fh:
                stat = fh.read()
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()   # after "pid (comm) "
        state, pgrp = fields[0], int(fields[2])
        if pgrp == pgid and state != "Z":
            pids.append(int(entry))
    return pids


def _start(argv, cwd):
    env = dict(os.environ, PYTHONUNBUFFERED="1", MPLBACKEND="Agg")
    return subprocess.Popen([sys.executable, "-m", "armctl", *argv], cwd=cwd, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            start_new_session=True)


def _wait_for(proc, moment, timeout=60.0):
    """Block until ``moment`` of the run: a line on stderr, or worker processes."""
    deadline = time.monotonic() + timeout
    if moment.startswith("workers"):
        while len(_group(proc.pid)) < 3:           # the parent and its two workers
            assert proc.poll() is None, "the run ended before its workers started"
            assert time.monotonic() < deadline
            time.sleep(0.02)
        return
    for line in proc.stderr:
        if moment in line.decode(errors="replace"):
            return
        assert time.monotonic() < deadline
    raise AssertionError(f"the run ended before {moment!r}")


def _kill_and_check_group(proc, sig, grace=5.0, group=False):
    """Send ``sig`` to the armctl process (``group``: to its whole process group, as a
    terminal's Ctrl-C does); no process of the group may outlive it long.

    Returns the exit status and the rest of stderr.
    """
    pgid = proc.pid
    try:
        if group:
            os.killpg(pgid, sig)
        else:
            proc.send_signal(sig)
        proc.wait(timeout=30)
        err = proc.stderr.read().decode(errors="replace")
        deadline = time.monotonic() + grace
        while _group(pgid) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = _group(pgid)
        assert not left, f"processes of ours still alive {grace} s after {sig!r}: {left}"
        return proc.returncode, err
    finally:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(pgid, signal.SIGKILL)    # never leave anything behind
        proc.stderr.close()


# Long enough (about 4 s of work on two idle cores) that a signal 0.3 s after the
# workers appear always lands mid-run: 100 patients could finish first on an idle
# machine, and the process then died of SIGTERM during interpreter exit (-15).
MC_ARGV = ["montecarlo", "--patients", "20000", "--workers", "2", "--chunk-size", "250",
           "--no-histories", "--quiet", "--out", "t.npz"]


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
@pytest.mark.parametrize("moment", ["workers running"])
def test_montecarlo_killed_leaves_no_process_and_an_intact_target(tmp_path, sig, moment):
    target = tmp_path / "t.npz"
    target.write_bytes(OLD)
    proc = _start(MC_ARGV, tmp_path)
    _wait_for(proc, moment)
    time.sleep(0.3)
    code, err = _kill_and_check_group(proc, sig)
    assert "Traceback" not in err
    assert code == (EXIT_SIGTERM if sig == signal.SIGTERM else -signal.SIGKILL)
    data = target.read_bytes()
    assert data == OLD or data.startswith(b"PK")      # old content, or a complete new npz
    # the next write to the same target removes any temporary the killed run left
    with atomic_open(target) as fh:
        fh.write(b"next")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["t.npz"]


def _old_report(path):
    with atomic_dir(path) as d:
        (d / "results.json").write_text('{"armctl_report": 1, "old": true}')


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL], ids=["SIGTERM", "SIGKILL"])
@pytest.mark.parametrize("moment, sections", [
    ("started in a background process", ["parameters", "requirements"]),  # the forked child runs
    ("writing", ["parameters"]),                                       # rendering, the swap
], ids=["child-running", "writing"])
def test_report_killed_leaves_no_process_and_an_intact_directory(tmp_path, sig, moment,
                                                                 sections):
    target = tmp_path / "rep"
    _old_report(target)
    proc = _start(["report", "--out", "rep", "--sections", *sections], tmp_path)
    _wait_for(proc, moment)
    code, err = _kill_and_check_group(proc, sig)
    assert "Traceback" not in err
    assert code in ((EXIT_SIGTERM, 0) if sig == signal.SIGTERM else (-signal.SIGKILL, 0))
    # DIR holds the complete old report or the complete new one
    names = sorted(p.name for p in target.iterdir())
    assert names in (["results.json"], ["figures", "report.html", "results.json"])
    if names == ["results.json"]:
        assert '"old": true' in (target / "results.json").read_text()
    if (moment, sig) == ("writing", signal.SIGKILL):
        # the next real run removes whatever temporary the killed one left
        proc = _start(["report", "--out", "rep", "--sections", "parameters", "--quiet"],
                      tmp_path)
        assert proc.wait(timeout=60) == 0
        proc.stderr.close()
        assert sorted(p.name for p in target.iterdir()) == ["figures", "report.html",
                                                            "results.json"]
    else:  # the next write to the same target (in-process, cheaper) does the same
        _old_report(target)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


def test_ctrl_c_of_a_report_stops_its_child_and_prints_one_line(tmp_path):
    target = tmp_path / "rep"
    _old_report(target)
    proc = _start(["report", "--out", "rep", "--sections", "parameters", "requirements"],
                  tmp_path)
    _wait_for(proc, "started in a background process")
    code, err = _kill_and_check_group(proc, signal.SIGINT, group=True)  # the terminal's way
    assert code == EXIT_SIGINT == 130
    assert err.strip().splitlines()[-1] == "armctl report: interrupted"
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    assert '"old": true' in (target / "results.json").read_text()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["rep"]


def test_a_closed_pipe_stops_quietly(tmp_path):
    # `armctl info | head -1`: the reader leaves; no "Broken pipe" error, no traceback
    r, w = os.pipe()
    proc = subprocess.Popen([sys.executable, "-m", "armctl", "info"], stdout=w,
                            stderr=subprocess.PIPE, cwd=tmp_path)
    os.close(w)
    os.close(r)                            # the reader leaves before armctl writes
    _, err = proc.communicate(timeout=60)
    assert err == b"" and proc.returncode == cli.EXIT_ERROR


def test_a_ctrl_c_during_a_fork_is_the_parents_and_not_the_childs():
    # The report and the Monte Carlo pool fork inside signals_deferred(); the child
    # ignores SIGINT before unblocking it, so a Ctrl-C that reaches it in between
    # (the old intermittent "Exception ignored in: ..." of the report test) is dropped,
    # and the parent's own copy raises KeyboardInterrupt once the fork is done.
    from armctl._io import forked_child_signals, signals_deferred

    pid = None
    with pytest.raises(KeyboardInterrupt):
        with signals_deferred():
            pid = os.fork()
            if pid == 0:  # pragma: no cover - the child
                try:
                    os.kill(os.getpid(), signal.SIGINT)
                    forked_child_signals()
                    time.sleep(0.05)
                    os._exit(0)
                except BaseException:
                    os._exit(3)
            # (Another thread of this process, numba's say, may take the process's
            # SIGINT at once: the interrupt then comes here rather than after the block.)
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.2)
    assert os.waitstatus_to_exitcode(os.waitpid(pid, 0)[1]) == 0
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    assert signal.pthread_sigmask(signal.SIG_BLOCK, []) == set()
