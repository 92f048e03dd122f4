"""``armctl report``: write the HTML report, its figures and results.json."""

from __future__ import annotations

import sys
import time
from pathlib import Path

from . import EXIT_INCOMPLETE, EXIT_OK, add_params_option, check_out

__all__ = ["register", "run"]


def register(sub) -> None:
    parser = sub.add_parser(
        "report", help="the full report: report.html, figures/*.png, results.json",
        description="Run every analysis (parameters, modes, Table 5.3, Bode plots, feedforward, "
                    "tracking, linear versus nonlinear, Monte Carlo) and write DIR/report.html "
                    "(self-contained), DIR/figures/*.png and DIR/results.json. Progress goes "
                    "to stderr, the path of report.html to stdout. Exit status 0 when every "
                    "section was computed, 5 when some section is not available (the report "
                    "says why), 1 on an error.")
    add_params_option(parser)
    parser.add_argument("--out", metavar="DIR", default="armctl-report",
                        help="report directory (default armctl-report; an earlier report "
                             "there is replaced)")
    parser.add_argument("--patients", type=int, default=1000, metavar="N",
                        help="Monte Carlo patients (default 1000, as in the thesis)")
    parser.add_argument("--seed", type=int, default=0, metavar="S",
                        help="Monte Carlo seed (default 0)")
    parser.add_argument("--sections", nargs="+", metavar="NAME", default=None,
                        help="compute only these sections (default all): parameters modal "
                             "step_table frequency feedforward tracking comparison montecarlo")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.set_defaults(func=run)


def run(args) -> int:
    from ..params import ArmParameters
    from ..report import build_report

    t0 = time.perf_counter()

    def progress(msg):
        if not args.quiet:
            print(f"armctl report [{time.perf_counter() - t0:5.1f} s] {msg}", file=sys.stderr,
                  flush=True)

    check_out(args, directory=True)  # fail before computing, not after
    p = None if args.params is None else ArmParameters.load(args.params)
    rep = build_report(p, args.out, patients=args.patients, seed=args.seed,
                       params_file=args.params, sections=args.sections, progress=progress)
    print(Path(rep.html))
    missing = rep.unavailable()
    if missing:
        print(f"armctl report: sections not available: {', '.join(missing)}", file=sys.stderr)
        return EXIT_INCOMPLETE
    return EXIT_OK
