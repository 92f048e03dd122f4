"""``armctl sensitivity``: global sensitivity of the arm's outputs to its eighteen parameters."""

from __future__ import annotations

import sys

from .._validate import MODELS
from ..sensitivity import METHODS, OUTPUTS, TOLERANCE, sensitivity
from . import EXIT_ERROR, EXIT_OK, add_params_option, check_out, load_params, save_result
from ._engine import add_engine_options, engine_from_args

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
    parser.add_argument("--model", choices=MODELS, default="nonlinear",
                        help="arm model of the equilibrium and Monte Carlo outputs (default: "
                             "nonlinear, eq. 3.43; linear: K⁻¹F of eq. 3.52); the step "
                             "metrics are always the linear model's")
    parser.add_argument("--method", choices=METHODS, default="sobol",
                        help="sobol: first-order and total indices with bootstrap intervals; "
                             "morris: elementary effects, needs SALib (default: sobol)")
    parser.add_argument("--n", type=int, default=None, metavar="N",
                        help="base sample (Sobol: power of 2, N·20 evaluations; default 512)")
    parser.add_argument("--dispersion", type=float, default=0.06, metavar="D",
                        help="relative dispersion of every parameter (default 0.06 = ±6%%)")
    parser.add_argument("--tolerance", type=float, default=TOLERANCE, metavar="T",
                        help="largest 95%% half-width of a resolved Sobol index; wider ones "
                             f"print as 'not resolved' with their interval (default "
                             f"{TOLERANCE:g})")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the Sobol/Morris sample and of the bootstrap intervals "
                             "(default 0)")
    parser.add_argument("--z0", type=float, default=0.15, metavar="M",
                        help="excitation of the step / Monte Carlo scenario [m] (default 0.15)")
    parser.add_argument("--top", type=int, default=5, metavar="K",
                        help="parameters shown per output (default 5)")
    parser.add_argument("--out", default=None, metavar="FILE.json",
                        help="save the full result as JSON (.json; checked before the run)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of text")
    add_engine_options(parser, "1")
    parser.set_defaults(func=run)


def run(args) -> int:
    out = check_out(args, suffixes=(".json",))
    if args.top < 1:
        raise ValueError(f"--top must be >= 1, got {args.top}")
    p = load_params(args)
    try:
        with engine_from_args(args) as engine:
            res = sensitivity(p, outputs=args.outputs, model=args.model, method=args.method,
                              n=args.n, dispersion=args.dispersion, tolerance=args.tolerance,
                              seed=args.seed, z0=args.z0, engine=engine)
    except ImportError as exc:
        print(f"armctl sensitivity: error: {exc}", file=sys.stderr)
        return EXIT_ERROR
    if args.json:
        print(res.to_json())
    else:
        print(res.table(args.top))
    if out is not None:
        if save_result(res.save, out, "sensitivity") != EXIT_OK:
            return EXIT_ERROR
        if not args.json:
            print(f"saved to {out}")
    return EXIT_OK

