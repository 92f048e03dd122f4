"""``armctl step``: settling time and overshoot of every DOF (Table 5.3)."""

from __future__ import annotations

from ..metrics import DEFINITIONS
from ..steps import MODELS, step_table
from . import add_params_option, load_params

__all__ = ["register", "run"]


def register(sub) -> None:
    parser = sub.add_parser(
        "step", help="settling time and overshoot after the excitation is removed (Table 5.3)",
        description=__doc__)
    add_params_option(parser)
    parser.add_argument("--z0", type=float, nargs="+", default=[0.05, 0.15, 0.25], metavar="M",
                        help="excitations removed at t = 0 [m] (default 0.05 0.15 0.25)")
    parser.add_argument("--model", choices=MODELS, default="linear",
                        help="linear (eq. 3.50) or nonlinear (eq. 3.43) model")
    parser.add_argument("--definition", choices=DEFINITIONS, default="matlab-r2021a",
                        help="step-metric definition (default matlab-r2021a, the thesis's)")
    parser.add_argument("--t-final", type=float, default=1.0, metavar="S",
                        help="simulated time [s] (default 1)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.set_defaults(func=run)


def run(args) -> int:
    p = load_params(args)
    table = step_table(p, z0=args.z0, model=args.model, definition=args.definition,
                       t_final=args.t_final)
    if args.json:
        print(table.to_json(indent=2))
    else:
        print(table)
    return 0
