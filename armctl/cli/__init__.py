"""The ``armctl`` command line.

Each subcommand lives in its own module of this package, exposing
``register(subparsers)``; :data:`COMMANDS` lists them in display order.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .. import __version__
from ..params import ArmParameters

__all__ = ["COMMANDS", "main", "add_params_option", "load_params"]

#: Subcommand modules, in the order ``armctl --help`` shows them.
COMMANDS: tuple[str, ...] = ("info", "track", "montecarlo", "step", "optimize", "report")


def add_params_option(parser: argparse.ArgumentParser) -> None:
    """Add ``--params FILE`` (a TOML file written by ``ArmParameters.save``)."""
    parser.add_argument("--params", metavar="FILE", default=None,
                        help="TOML parameter file (default: Table 5.2 of the thesis)")


def load_params(args: argparse.Namespace) -> ArmParameters:
    """The parameters named by ``--params``, or Table 5.2's."""
    path = getattr(args, "params", None)
    return ArmParameters.thesis() if path is None else ArmParameters.load(path)


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand registered."""
    parser = argparse.ArgumentParser(
        prog="armctl",
        description="Analysis and control of a 5-DOF human arm / upper-limb exoskeleton model.")
    parser.add_argument("--version", action="version", version=f"armctl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``armctl`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, OSError, RuntimeError) as exc:
        print(f"armctl {args.command}: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
