"""``armctl optimize``: the design optimisation of the masses, springs and dampers (section 3.4)."""

from __future__ import annotations

import json
import sys

from . import (
    EXIT_ERROR,
    EXIT_NOT_MET,
    EXIT_OK,
    check_out,
    load_params,
    requirement_set,
    save_result,
)

__all__ = ["register", "run"]


def register(sub) -> None:
    parser = sub.add_parser(
        "optimize", help="optimise masses, springs and dampers (eqs. 3.53, 3.54)",
        description="Optimise the design masses, springs and dampers (eq. 3.53; fifteen for the "
                    "thesis arm) under the "
                    "settling-time and overshoot constraints of eq. (3.54), SLSQP on "
                    "log-scaled variables within anthropometric bounds, and print the "
                    f"optimum. Exit status {EXIT_OK} when the optimum meets every "
                    f"requirement, {EXIT_NOT_MET} when the optimisation ends infeasible or "
                    "the optimum fails a requirement on the full Table 5.3 re-check, "
                    f"{EXIT_ERROR} on an error (the result is printed before a save that "
                    "fails).")
    parser.add_argument("--start", default=None, metavar="FILE",
                        help="starting design, a TOML parameter file of the --arm model "
                             "(default: its defaults, Table 5.2 for the thesis arm)")
    parser.add_argument("--seed", type=int, default=None, metavar="N",
                        help="perturb the start: every parameter times U[0.7, 1.3] (seed N)")
    parser.add_argument("--z0", type=float, nargs="+", default=[0.15], metavar="M",
                        help="excitation(s) at which the requirements are imposed [m] "
                             "(default 0.15)")
    parser.add_argument("--requirements", default=None, metavar="NAME|FILE.toml",
                        help="requirement set: 'thesis-design' (eq. 3.54 + 60 N·m) or a TOML "
                             "file (default: settling time < 0.1 s, overshoot < 15 %%)")
    parser.add_argument("--robust", type=int, default=None, metavar="N",
                        help="also impose the requirements on N seeded patients at ±6 %%")
    parser.add_argument("--method", choices=("SLSQP", "trust-constr"), default="SLSQP",
                        help="scipy.optimize.minimize method (default SLSQP)")
    parser.add_argument("--maxiter", type=int, default=200, metavar="N",
                        help="iteration limit of the optimiser (default 200)")
    parser.add_argument("--out", metavar="FILE.toml", default=None,
                        help="write the optimal parameters (.toml, loadable by --params; "
                             "checked before the run)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")
    parser.set_defaults(func=run)


def run(args) -> int:
    from .._io import jsonable
    from .._progress import progress
    from ..optimize import optimize_parameters, random_start

    out = check_out(args, suffixes=(".toml",))   # fail before optimising, not after
    if args.maxiter < 0:
        raise ValueError(f"--maxiter must be >= 0, got {args.maxiter}")
    start = load_params(args, "start")
    if args.seed is not None:
        if args.seed < 0:
            raise ValueError(f"--seed must be >= 0, got {args.seed}")
        start = random_start(args.seed, base=start)
    requirements = requirement_set(args.requirements)
    if args.robust is not None and args.robust < 1:
        raise ValueError(f"--robust must be a number of patients >= 1, got {args.robust}")
    bar = progress(args.maxiter, "optimize", unit="it", leave=False)

    def callback(iteration, objective, violation):
        bar.update(1)
        bar.set_postfix(f=f"{objective:.4g}", violation=f"{violation:.2g}")

    try:
        res = optimize_parameters(start, z0=args.z0, method=args.method,
                                  maxiter=args.maxiter, callback=callback,
                                  requirements=requirements, robust=args.robust)
    finally:
        bar.close()
    ok = res.feasible and (res.check is None or res.check.passed)
    if args.json:
        print(json.dumps(jsonable(res.to_dict()), indent=2, allow_nan=False))
    else:
        print(res)
    if out is not None:
        if save_result(res.params.save, out, "optimize") != EXIT_OK:
            return EXIT_ERROR
        if not args.json:
            print(f"optimal parameters written to {out}")
    if not ok:
        why = ("ended infeasible" if not res.feasible
               else "fails a requirement on the Table 5.3 re-check")
        print(f"armctl optimize: the optimisation {why} (exit {EXIT_NOT_MET})",
              file=sys.stderr)
        return EXIT_NOT_MET
    return EXIT_OK
