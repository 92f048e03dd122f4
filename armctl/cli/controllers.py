"""``armctl controllers``: the thesis's open-loop feedforward against feedback controllers."""

from __future__ import annotations

import json
import sys

from .._io import atomic_open, jsonable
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


def _sample_time(text):
    if text.strip().lower() == "none":
        return None
    value = float(text)
    if not value > 0:
        raise ValueError(f"--sample-time must be a positive number of seconds or 'none', "
                         f"got {text!r}")
    return value


def _sweep(args, p, save, plot, engine) -> int:
    from ..patients import sample_patients
    from ..sampled import hardware_sweep

    sw = hardware_sweep(p, sample_patients(p, args.patients, seed=args.seed), seed=args.seed,
                        engine=engine)
    text = json.dumps(jsonable(sw.to_dict()), indent=2)
    print(text if args.json else sw)
    if save is not None:
        with atomic_open(save, "w", encoding="utf-8") as fh:
            fh.write(text)
        print(f"sweep written to {save}", file=sys.stderr)
    if plot is not None:
        import matplotlib
        matplotlib.use("Agg")
        save_figure(sw.plot()[0].figure, plot)
    return EXIT_OK


def register(sub) -> None:
    parser = sub.add_parser(
        "controllers", help="compare feedback controllers with the open-loop feedforward",
        description="Design LQR, LQI, LQG, PID and sliding-mode controllers for the arm "
                    "(thesis section 6.2, future work) and compare them with the open-loop "
                    "feedforward on the nominal response, the Monte Carlo patients, "
                    "stability, margins, transmissibility and sensor noise "
                    "(armctl.compare_controllers). The sampled-data laws (armctl.sampled: "
                    "discrete LQG, PID and sliding mode at --sample-time with a one-sample "
                    "delay, an encoder on θ, a displacement sensor on y1 and an actuator lag) "
                    "come first; the continuous-time designs on ideal measurements follow, "
                    "labelled ideal. --sweep runs the default sampled design over sample rate "
                    f"and encoder resolution instead. Exit status {EXIT_UNSTABLE} when some "
                    "patient is unstable under a controller.")
    add_params_option(parser)
    parser.add_argument("--patients", type=int, default=1000, metavar="N",
                        help="Monte Carlo patients per controller (default 1000)")
    parser.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    parser.add_argument("--controllers", default=",".join(CONTROLLERS), metavar="LIST",
                        help=f"comma-separated subset of {','.join(CONTROLLERS)} "
                             "(default: all)")
    parser.add_argument("--sample-time", type=_sample_time, default=1e-3, metavar="S",
                        help="sample time of the sampled-data laws [s] (default 0.001); "
                             "'none' compares the ideal continuous-time designs only")
    parser.add_argument("--sweep", action="store_true",
                        help="instead of the comparison: the default sampled design (LQG) at "
                             "250, 500, 1000 and 2000 Hz with 12, 14, 17 and 20-bit encoders "
                             "(p99 |final θ error| and RMS sensor torque; --plot draws it)")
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
        if args.sweep:
            return _sweep(args, p, save, plot, engine)
        cmp = compare_controllers(p, names, n=args.patients, seed=args.seed, engine=engine,
                                  sample_time=args.sample_time)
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
