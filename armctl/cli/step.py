"""``armctl step``: settling time and overshoot of every DOF (Table 5.3)."""

from __future__ import annotations

import sys
import warnings

from .._validate import MODELS
from ..metrics import DEFINITIONS, SETTLING_THRESHOLD
from ..thesis import TABLE_5_3_CONVENTION, TABLE_5_3_Z0
from . import EXIT_OK, EXIT_UNSTABLE, add_params_option, load_params

__all__ = ["register", "run"]


def register(sub) -> None:
    parser = sub.add_parser(
        "step", help="settling time and overshoot after the excitation is removed (Table 5.3)",
        description="Release the arm from its equilibrium under each z0 (eq. 3.51), let it "
                    "settle to the unforced one (eq. 3.52) and print the settling time and "
                    "overshoot of every DOF beside Table 5.3. Exit status "
                    f"{EXIT_UNSTABLE} when a response is unstable or has not settled by "
                    "--t-final (the table still prints, flagged, with ts = inf).")
    add_params_option(parser)
    parser.add_argument("--z0", type=float, nargs="+", default=list(TABLE_5_3_Z0), metavar="M",
                        help="excitations removed at t = 0 [m] (default 0.05 0.15 0.25)")
    parser.add_argument("--model", choices=MODELS, default="linear",
                        help="linear (eq. 3.50) or nonlinear (eq. 3.43) model")
    parser.add_argument("--definition", choices=DEFINITIONS, default=TABLE_5_3_CONVENTION,
                        help="step-metric definition (default matlab-r2021a, the thesis's)")
    parser.add_argument("--t-final", type=float, default=None, metavar="S",
                        help="simulated time [s] (default 1)")
    parser.add_argument("--settling-threshold", type=float, default=SETTLING_THRESHOLD,
                        metavar="F", help="settling band as a fraction (default 0.02 = 2 %%)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.set_defaults(func=run)


def run(args) -> int:
    from ..metrics import NotSettledWarning
    from ..response import DEFAULT_T_FINAL, step_table
    from ..tracking import UnstableSystemWarning

    p = load_params(args)
    with warnings.catch_warnings():
        # the flags are printed below, once, as one line
        warnings.simplefilter("ignore", NotSettledWarning)
        warnings.simplefilter("ignore", UnstableSystemWarning)
        table = step_table(p, z0=args.z0, model=args.model, definition=args.definition,
                           t_final=DEFAULT_T_FINAL if args.t_final is None else args.t_final,
                           settling_threshold=args.settling_threshold)
    if args.json:
        print(table.to_json(indent=2))
    else:
        print(table)
    if not table.settled:
        print(f"armctl step: warning: {table.status}: " + "; ".join(table.flags()),
              file=sys.stderr)
        return EXIT_UNSTABLE
    return EXIT_OK
