"""Signals and exit statuses of the ``armctl`` command line."""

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
