"""``armctl sensitivity``: global sensitivity of the arm's outputs to its eighteen parameters."""

from __future__ import annotations

import sys

from ..sensitivity import METHODS, OUTPUTS, sensitivity
from . import EXIT_ERROR, EXIT_OK, add_params_option, check_out, load_params

__all__ = ["register", "run"]


def register(sub) -> None:
    parser = sub.add_parser("sensitivity", help="Sobol / Morris indices of the 18 parameters",
                            description="Sobol indices (first-order and total, with "
                            "confidence intervals and a convergence check N against N/2) or "
                            "Morris elementary effects of the fifteen design parameters and "
                            "L, Lg, J, each varied by ±dispersion. Morris needs the optional "
                            "extra armctl[sensitivity] (SALib); Sobol runs on numpy alone.")
    add_params_option(parser)
    parser.add_argument("--outputs", nargs="+", choices=OUTPUTS, default=["step"],
                        help="output groups (default: step = settling time and overshoot "
                             "per DOF)")
    parser.add_argument("--method", choices=METHODS, default="sobol",
                        help="Sobol indices or Morris elementary effects (default sobol)")
    parser.add_argument("--n", type=int, default=None, metavar="N",
                        help="base sample (Sobol: power of 2, N·20 evaluations; default 512)")
    parser.add_argument("--dispersion", type=float, default=0.06, metavar="D",
                        help="relative dispersion of every parameter (default 0.06 = ±6%%)")
    parser.add_argument("--seed", type=int, default=0, metavar="S",
                        help="seed of the parameter sample (default 0)")
    parser.add_argument("--z0", type=float, default=0.15, metavar="M",
                        help="excitation of the step / Monte Carlo scenario [m] (default 0.15)")
    parser.add_argument("--top", type=int, default=5, metavar="K",
                        help="parameters shown per output (default 5)")
    parser.add_argument("--out", default=None, metavar="FILE.json",
                        help="save the full result as JSON")
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")
    parser.set_defaults(func=run)


def run(args) -> int:
    out = check_out(args)
    if args.top < 1:
        raise ValueError(f"--top must be >= 1, got {args.top}")
    p = load_params(args)
    try:
        res = sensitivity(p, outputs=args.outputs, method=args.method, n=args.n,
                          dispersion=args.dispersion, seed=args.seed, z0=args.z0)
    except ImportError as exc:
        print(f"armctl sensitivity: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    if args.json:
        print(res.to_json())
    else:
        print(res.__str__() if args.top == 5 else _text(res, args.top))
    if out is not None:
        try:
            res.save(out)
        except OSError as exc:
            print(f"armctl sensitivity: error: the result above was not saved: {exc}",
                  file=sys.stderr)
            return EXIT_ERROR
        if not args.json:
            print(f"saved to {out}")
    return EXIT_OK


def _text(res, k):
    lines = [res._title()]
    for o in res.indices:
        ranked = ", ".join(f"{name} {v:.3g} ± {c:.2g}" for name, v, c in res.ranked(o, k))
        lines.append(f"  {o}: {ranked}")
    return "\n".join(lines)
