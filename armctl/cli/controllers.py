"""``armctl controllers``: the thesis's open-loop feedforward against feedback controllers."""

from __future__ import annotations

import sys

from .._validate import CONTROLLERS
from . import (
    EXIT_OK,
    EXIT_UNSTABLE,
    add_params_option,
    check_out,
    check_plot,
    load_params,
    save_figure,
)
from ._engine import add_engine_options, engine_from_args

__all__ = ["register", "run"]


def _names(text):
    names = [s.strip().lower() for s in text.split(",") if s.strip()]
    bad = [s for s in names if s not in CONTROLLERS]
    if bad or not names:
        raise ValueError(f"--controllers must be a comma-separated list of {CONTROLLERS}, "
                         f"got {text!r}")
    return names


def register(sub) -> None:
    parser = sub.add_parser(
        "controllers", help="compare feedback controllers with the open-loop feedforward",
        description="Design LQR, LQI, LQG, PID and sliding-mode controllers for the arm "
                    "(thesis section 6.2, future work) and compare them with the open-loop "
                    "feedforward on the nominal response, the Monte Carlo patients, "
                    "stability, margins, transmissibility and sensor noise "
                    f"(armctl.compare_controllers). Exit status {EXIT_UNSTABLE} when some "
                    "patient is unstable under a controller.")
    add_params_option(parser)
    parser.add_argument("--patients", type=int, default=1000, metavar="N",
                        help="Monte Carlo patients per controller (default 1000)")
    parser.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS), metavar="LIST",
                        help=f"comma-separated subset of {','.join(CONTROLLERS)} "
                             "(default: all)")
    add_engine_options(parser, "1")
    parser.add_argument("--json", action="store_true", help="print the comparison as JSON")
    parser.add_argument("--save", default=None, metavar="FILE",
                        help="write the comparison as JSON (.json; checked before the run)")
    parser.add_argument("--plot", default=None, metavar="FILE",
                        help="save the error histories side by side (.png, .pdf, .svg; "
                             "checked before the run)")
    parser.set_defaults(func=run)


def run(args) -> int:
    save = check_out(args, "save", suffixes=(".json",))
    plot = check_plot(args)
    names = _names(args.controllers)
    from ..comparison import compare_controllers

    p = load_params(args)
    with engine_from_args(args) as engine:
        cmp = compare_controllers(p, names, n=args.patients, seed=args.seed, engine=engine)
    print(cmp.to_json() if args.json else cmp)
    if save is not None:
        print(f"comparison written to {cmp.save(save)}", file=sys.stderr)
    if plot is not None:
        import matplotlib
        matplotlib.use("Agg")
        save_figure(cmp.plot(), plot)
    unstable = [r.name for r in cmp.rows if r.stable < r.n]
    if unstable:
        print(f"armctl controllers: unstable patients under {', '.join(unstable)}",
              file=sys.stderr)
        return EXIT_UNSTABLE
    return EXIT_OK
