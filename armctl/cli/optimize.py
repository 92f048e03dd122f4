"""``armctl optimize``: the fifteen-parameter design optimisation (section 3.4)."""

from __future__ import annotations

import json
import sys

from ..optimize import optimize_parameters, random_start
from ..params import ArmParameters

__all__ = ["register", "run"]


def register(sub) -> None:
    parser = sub.add_parser(
        "optimize", help="optimise masses, springs and dampers (eqs. 3.53, 3.54)",
        description=__doc__)
    parser.add_argument("--start", default="thesis", metavar="thesis|FILE",
                        help="starting design: 'thesis' (Table 5.2) or a TOML parameter file")
    parser.add_argument("--seed", type=int, default=None, metavar="N",
                        help="perturb the start: every parameter times U[0.7, 1.3] (seed N)")
    parser.add_argument("--z0", type=float, nargs="+", default=[0.15], metavar="M",
                        help="excitation(s) at which the requirements are imposed [m] "
                             "(default 0.15)")
    parser.add_argument("--method", choices=("SLSQP", "trust-constr"), default="SLSQP")
    parser.add_argument("--maxiter", type=int, default=200, metavar="N")
    parser.add_argument("--out", metavar="FILE.toml", default=None,
                        help="write the optimal parameters (loadable by --params)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")
    parser.set_defaults(func=run)


def _progress(maxiter):
    """A tqdm bar on an interactive stderr, else None (silent)."""
    if not sys.stderr.isatty():
        return None
    try:
        from tqdm import tqdm
    except ImportError:
        return None
    return tqdm(total=maxiter, desc="optimize", unit="it", file=sys.stderr, leave=False)


def run(args) -> int:
    if args.start == "thesis":
        start = ArmParameters.thesis()
    else:
        start = ArmParameters.load(args.start)
    if args.seed is not None:
        start = random_start(args.seed, base=start)
    bar = _progress(args.maxiter)

    def callback(iteration, objective, violation):
        if bar is not None:
            bar.update(1)
            bar.set_postfix(f=f"{objective:.4g}", violation=f"{violation:.2g}")

    try:
        res = optimize_parameters(start, z0=args.z0, method=args.method,
                                  maxiter=args.maxiter, callback=callback)
    finally:
        if bar is not None:
            bar.close()
    if args.out:
        res.params.save(args.out)
    if args.json:
        print(json.dumps(res.to_dict(), indent=2))
    else:
        print(res)
        if args.out:
            print(f"optimal parameters written to {args.out}")
    return 0 if res.feasible else 1
