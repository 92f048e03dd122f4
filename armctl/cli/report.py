"""``armctl report``: write the HTML report, its figures and results.json."""

from __future__ import annotations

import argparse
import sys
import textwrap
import time
from pathlib import Path

from . import (
    EXIT_ERROR,
    EXIT_INCOMPLETE,
    EXIT_OK,
    EXIT_UNSTABLE,
    add_params_option,
    check_out,
    load_params,
)

__all__ = ["register", "run"]


def register(sub) -> None:
    from ..report.sections import REGISTRY

    sections = [s for s in REGISTRY if s.compute is not None]
    parser = sub.add_parser(
        "report", help="the full report: report.html, figures/*.png, results.json",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description=textwrap.fill(
            "Run every analysis and write DIR/report.html (self-contained), "
            "DIR/figures/*.png and DIR/results.json. Progress goes to stderr, the path of "
            f"report.html to stdout. Exit status {EXIT_OK} when every section was computed "
            f"and nothing is flagged, {EXIT_UNSTABLE} when a section is flagged (an unstable "
            "arm, an unsettled response, diverged patients; the page shows a banner), "
            f"{EXIT_INCOMPLETE} when some section is not available (the report says why), "
            f"{EXIT_ERROR} on an error.", 79)
        + "\n\nsections (--sections NAME ...):\n"
        + "\n".join(f"  {s.name:<14}{s.title}" for s in sections))
    add_params_option(parser)
    parser.add_argument("--out", metavar="DIR", default="armctl-report",
                        help="report directory (default armctl-report; an earlier report "
                             "there is replaced; its parent directory must exist)")
    parser.add_argument("--patients", type=int, default=1000, metavar="N",
                        help="Monte Carlo patients (default 1000, as in the thesis)")
    parser.add_argument("--seed", type=int, default=0, metavar="S",
                        help="Monte Carlo seed (default 0)")
    parser.add_argument("--sections", nargs="+", metavar="NAME", default=None,
                        help="compute only these sections (default all; listed above)")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    parser.set_defaults(func=run)


def run(args) -> int:
    from ..report import build_report
    from ..report.html import not_met_text

    t0 = time.perf_counter()

    def progress(msg):
        if not args.quiet:
            print(f"armctl report [{time.perf_counter() - t0:5.1f} s] {msg}", file=sys.stderr,
                  flush=True)

    out = check_out(args, directory=True)  # fail before computing, not after
    p = load_params(args)
    rep = build_report(p, out, patients=args.patients, seed=args.seed,
                       params_file=args.params, sections=args.sections, progress=progress)
    print(Path(rep.html))
    for name, f in rep.flags():
        print(f"armctl report: FLAG {name}: {f['status']}: {f['message']}", file=sys.stderr)
    for n in rep.not_met():
        print(f"armctl report: NOT MET {n['section']}: {not_met_text(n)}", file=sys.stderr)
    missing = rep.unavailable()
    if missing:
        print(f"armctl report: sections not available: {', '.join(missing)}", file=sys.stderr)
    if rep.status == "unstable":
        return EXIT_UNSTABLE
    return EXIT_INCOMPLETE if missing else EXIT_OK
