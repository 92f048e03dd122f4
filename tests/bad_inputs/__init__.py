"""Tables of bad inputs, one module per area, collected by tests/test_bad_input.py.

Each module defines ``CASES``: a list of :class:`Bad` (a call into the public
API) and :class:`BadCli` (an ``armctl`` command line, run in-process). Every
case asserts the exception type or exit code **and** that the message names
the offending argument, value or file (``match`` is a regular expression
searched in the message / stderr).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class Bad:
    """A call that must raise ``error`` with a message matching ``match``.

    ``call`` takes no argument, or one: a fresh temporary directory (``Path``)
    for cases that need files.
    """

    id: str
    call: Callable
    error: type | tuple[type, ...]
    match: str
    needs_tmp: bool = False


@dataclass(frozen=True)
class BadCli:
    """``armctl ARGV`` must exit with ``exit_code`` and print ``match`` on stderr.

    ``argv`` is a list of strings, or a callable taking a temporary directory
    (``Path``) and returning the list (for cases that write files first).
    ``stdout_json`` asserts that whatever was printed on stdout is strict JSON.
    """

    id: str
    argv: list[str] | Callable[[Path], list[str]]
    exit_code: int
    match: str
    stdout_json: bool = False
    extra: dict = field(default_factory=dict)
