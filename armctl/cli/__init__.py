"""The ``armctl`` command line.

Each subcommand lives in its own module of this package, exposing
``register(subparsers)``; :data:`COMMANDS` lists them in display order.

Exit status (the same for every subcommand; docs/reliability.md):

==========================  ====  ==============================================
constant                    code  meaning
==========================  ====  ==============================================
:data:`EXIT_OK`             0     done, every result as asked
:data:`EXIT_ERROR`          1     an error (bad value, unreadable file, ...): one
                                  line on stderr naming the argument/value/file
:data:`EXIT_USAGE`          2     bad command line (argparse)
:data:`EXIT_NOT_MET`        3     computed, but a requirement is not met (e.g. an
                                  infeasible optimisation)
:data:`EXIT_UNSTABLE`       4     computed, but a response is unstable or did not
                                  settle within the horizon
:data:`EXIT_INCOMPLETE`     5     computed in part: some report section is not
                                  available (the report says why)
:data:`EXIT_SIGINT`         130   interrupted by Ctrl-C (SIGINT)
:data:`EXIT_SIGTERM`        143   terminated by SIGTERM
==========================  ====  ==============================================

On SIGINT and SIGTERM one line goes to stderr (no traceback), files being
written are left as they were (no temporary remains) and worker processes are
stopped. When the reader of stdout goes away (``armctl info | head -1``) the
command stops quietly with status 1.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import sys
from pathlib import Path

from .. import __version__
from .._io import Terminated, check_output_path, end_startup_interrupts, sigterm_as_interrupt

__all__ = ["COMMANDS", "EXIT_CODES", "EXIT_ERROR", "EXIT_INCOMPLETE", "EXIT_NOT_MET",
           "EXIT_OK", "EXIT_SIGINT", "EXIT_SIGTERM", "EXIT_UNSTABLE", "EXIT_USAGE",
           "add_params_option", "build_parser", "check_out", "check_plot", "load_params",
           "main", "requirement_set", "save_figure", "save_result"]

#: Subcommand modules, in the order ``armctl --help`` shows them.
COMMANDS: tuple[str, ...] = ("info", "track", "montecarlo", "step", "optimize", "sensitivity",
                              "report", "controllers")

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_USAGE = 2
EXIT_NOT_MET = 3
EXIT_UNSTABLE = 4
EXIT_INCOMPLETE = 5
EXIT_SIGINT = 130
EXIT_SIGTERM = 143

#: Every exit status of ``armctl`` and what it means.
EXIT_CODES: dict[int, str] = {
    EXIT_OK: "done",
    EXIT_ERROR: "error (the message names the argument, value or file)",
    EXIT_USAGE: "bad command line",
    EXIT_NOT_MET: "a requirement is not met (e.g. infeasible optimisation)",
    EXIT_UNSTABLE: "a response is unstable or did not settle within the horizon",
    EXIT_INCOMPLETE: "some report section is not available",
    EXIT_SIGINT: "interrupted (SIGINT, Ctrl-C)",
    EXIT_SIGTERM: "terminated (SIGTERM)",
}


def add_params_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--params FILE`` (a TOML file written by ``ArmParameters.save``)."""
    parser.add_argument("--params", metavar="FILE", default=None,
                        help="TOML parameter file (default: the --arm model's defaults, "
                             "Table 5.2 for the thesis arm); its model must be --arm's")


def _add_arm_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--arm NAME``, the arm model of every command (:data:`armctl.ARM_MODELS`)."""
    from ..arms import ARM_MODELS

    parser.add_argument("--arm", choices=ARM_MODELS, default="thesis",
                        help="arm model (default thesis: the thesis's five DOFs; arm6 adds "
                             "the forearm's vertical displacement yf)")


def load_params(args: argparse.Namespace, option: str = "params"):
    """The parameter object of ``--arm`` and ``--params`` (the one place the CLI builds it).

    Without ``--params`` (``args.<option>``), the defaults of the ``--arm``
    model (``armctl.arm_model(name).defaults()``: Table 5.2 for "thesis");
    with it, the file, whose model must be ``--arm``'s.

    Raises
    ------
    ValueError
        Naming the option and the file: an empty path, a file that is not
        UTF-8 TOML (binary, UTF-16, ...), bad values, or a file of another model.
    """
    from ..arms import arm_model

    model = arm_model(getattr(args, "arm", "thesis"))
    path = getattr(args, option, None)
    flag = "--" + option.replace("_", "-")
    if path is None:
        return model.defaults()
    if not str(path).strip():
        raise ValueError(f"{flag}: empty path {path!r}; give a TOML parameter file")
    try:
        p = model.parameters_type.load(path)
    except ValueError as exc:  # the loader names the file; say which option gave it
        raise ValueError(f"{flag} {exc}") from None
    except OSError as exc:
        raise type(exc)(f"{flag} {path}: {exc.strerror or exc}") from None
    if p.model.name != model.name:
        raise ValueError(f"{flag} {path}: parameters of the {p.model.name!r} arm model, "
                         f"not of --arm {model.name}; give --arm {p.model.name}")
    return p


def check_out(args: argparse.Namespace, attr: str = "out", *, directory: bool = False,
              suffixes=None, kind: str = "suffix"):
    """Check ``args.<attr>`` (``--out``, ``--save``, ...) before computing; None when not given.

    :func:`armctl._io.check_output_path` naming the option in its messages, and,
    with ``suffixes``, the file name must end in one of them (case-insensitive),
    so that a long run does not end in a refused file name.
    """
    value = getattr(args, attr, None)
    if value is None:
        return None
    option = "--" + attr.replace("_", "-")
    path = check_output_path(value, option, directory=directory)
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise ValueError(f"{option} {str(path)!r}: "
                         + (f"unknown {kind} '{path.suffix}'" if path.suffix else "no suffix")
                         + "; give a file name ending in " + (", ".join(suffixes[:-1])
                                                              + " or " if suffixes[1:]
                                                              else "") + suffixes[-1])
    return path


def check_plot(args: argparse.Namespace, attr: str = "plot"):
    """:func:`check_out` of ``--plot FILE``: a format matplotlib writes (.png, .pdf, .svg, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    formats = tuple("." + f for f in sorted(FigureCanvasBase.get_supported_filetypes()))
    return check_out(args, attr, suffixes=formats, kind="figure format")


def save_figure(fig, path) -> None:
    """Write a matplotlib figure to ``path`` atomically (:func:`armctl._io.atomic_open`),
    close it and say so on stderr."""
    import matplotlib.pyplot as plt

    from .._io import atomic_open

    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format=Path(path).suffix[1:].lower(), dpi=120)
    plt.close(fig)
    print(f"figure written to {path}", file=sys.stderr)


def save_result(save, path, command: str) -> int:
    """``save(path)`` of a result already printed: :data:`EXIT_OK`, or one line on stderr
    and :data:`EXIT_ERROR` when the file cannot be written."""
    try:
        save(path)
    except OSError as exc:
        print(f"armctl {command}: error: the result above was not saved: {exc}", file=sys.stderr)
        return EXIT_ERROR
    return EXIT_OK


def requirement_set(value):
    """The requirement set named by ``--requirements`` (a set name or a TOML file); None
    when not given. Read before the run, so that a bad file is reported at once."""
    if value is None:
        return None
    from ..requirements import as_requirement_set

    if not str(value).strip():
        raise ValueError("--requirements: empty path; give 'thesis-mc', 'thesis-design' or a "
                         "TOML file")
    try:
        return as_requirement_set(value)
    except ValueError as exc:
        raise ValueError(f"--requirements: {exc}") from None


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="armctl",
        description="Analysis and control of a human arm / upper-limb exoskeleton model "
                    "(the thesis's five DOFs, or another arm model with --arm).",
        epilog="exit status: " + "; ".join(f"{k} {v}" for k, v in EXIT_CODES.items()))
    parser.add_argument("--version", action="version", version=f"armctl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    for command in sub.choices.values():
        _add_arm_option(command)
    return parser


def _silence_stdout() -> None:
    """Point stdout at /dev/null so that the interpreter's final flush does not fail."""
    import os

    with contextlib.suppress(OSError, ValueError, AttributeError):
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)


def _sizes(args) -> str:
    """`` with --n 1024, --patients 100`` for the size options a command was given."""
    given = [f"--{k.replace('_', '-')} {getattr(args, k)}" for k in ("n", "patients", "t_final")
             if getattr(args, k, None) is not None]
    return f" with {', '.join(given)}" if given else ""


def main(argv=None) -> int:
    """Entry point of the ``armctl`` console script; returns the exit status.

    Errors are one line on stderr and an exit status of :data:`EXIT_CODES`:
    ValueError, OSError, RuntimeError and MemoryError exit 1, Ctrl-C 130 (also
    during the imports before ``main`` runs, :func:`armctl._io.startup_interrupts`),
    SIGTERM 143.
    """
    end_startup_interrupts()
    command = "armctl"
    try:
        with sigterm_as_interrupt():
            parser = build_parser()
            args = parser.parse_args(argv)
            if not getattr(args, "func", None):
                parser.print_help()
                return EXIT_USAGE
            command = f"armctl {args.command}"
            from .. import kernels

            try:
                with kernels.compile_notice(not getattr(args, "quiet", False)):
                    code = int(args.func(args) or 0)
                sys.stdout.flush()  # a closed pipe shows here, not at interpreter exit
                return code
            except BrokenPipeError:  # `armctl info | head -1`: the reader left; say nothing
                _silence_stdout()
                return EXIT_ERROR
            except (ValueError, OSError, RuntimeError) as exc:
                print(f"{command}: error: {exc}", file=sys.stderr)
                return EXIT_ERROR
            except MemoryError as exc:
                print(f"{command}: error: out of memory{_sizes(args)}: {exc or 'MemoryError'}; "
                      "give a smaller problem", file=sys.stderr)
                return EXIT_ERROR
    except Terminated:
        print(f"{command}: terminated (SIGTERM)", file=sys.stderr)
        return EXIT_SIGTERM
    except KeyboardInterrupt:
        print(f"{command}: interrupted", file=sys.stderr)
        return EXIT_SIGINT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
