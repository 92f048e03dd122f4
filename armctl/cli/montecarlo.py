"""``armctl montecarlo``: Monte Carlo over random patients (thesis section 5.5)."""

from __future__ import annotations

from .._validate import MODELS
from ..engine import DEFAULT_CHUNK_SIZE
from ..thesis import MONTE_CARLO
from . import EXIT_NOT_MET, EXIT_OK, add_params_option, check_out, load_params, requirement_set
from ._engine import add_engine_options, engine_from_args

__all__ = ["register", "run"]


def register(sub) -> None:
    parser = sub.add_parser(
        "montecarlo", help="Monte Carlo over random patients under the feedforward torque",
        description="Simulate random patients, the nominal arm with every design parameter, "
        "L, Lg and J scaled by U(1-d, 1+d), each released from its equilibrium under "
        "z0 ~ U(0.05, 0.25) m under the nominal feedforward torque, and print the statistics "
        f"of the final errors, peak torques and settling times. Exit status {EXIT_NOT_MET} "
        "with --requirements when the yield (the fraction of patients meeting every "
        "requirement) is below --min-yield (default 1: every patient).")
    add_params_option(parser)
    parser.add_argument("--patients", type=int, default=MONTE_CARLO.n_patients, metavar="N",
                        help=f"number of patients (default {MONTE_CARLO.n_patients})")
    parser.add_argument("--seed", type=int, default=0, help="root seed (default 0)")
    parser.add_argument("--model", choices=MODELS, default="nonlinear",
                        help="patient model (default nonlinear)")
    parser.add_argument("--feedforward", choices=MODELS, default=None,
                        help="model the nominal feedforward is designed with "
                             "(default: same as --model)")
    parser.add_argument("--dispersion", type=float, default=MONTE_CARLO.dispersion, metavar="D",
                        help="relative parameter dispersion (default "
                             f"{MONTE_CARLO.dispersion:g} = ±{100 * MONTE_CARLO.dispersion:g}%%)")
    parser.add_argument("--distribution", choices=("uniform", "normal"), default="uniform",
                        help="distribution of the parameter factors (default uniform)")
    parser.add_argument("--t-final", type=float, default=1.0, metavar="S",
                        help="horizon [s] (default 1)")
    parser.add_argument("--dt", type=float, default=1e-3, metavar="S",
                        help="output interval [s] (default 0.001)")
    add_engine_options(parser, "CPU count when there is more than one chunk")
    parser.add_argument("--out", default=None, metavar="FILE",
                        help="save the run to FILE (.npz; checked before the run starts)")
    parser.add_argument("--no-histories", action="store_true",
                        help="keep per-patient final values and metrics only (plus the "
                             "histories of a seeded sample): memory bounded by the chunk "
                             "size, for 1e5-1e6 patients")
    parser.add_argument("--json", action="store_true", help="print the summary as JSON")
    parser.add_argument("--requirements", default=None, metavar="NAME|FILE.toml",
                        help="also print the yield: the fraction of patients meeting the "
                             "requirements ('thesis-mc': the thesis's Monte Carlo claims; "
                             "'thesis-design': eq. (3.54) + 60 N·m on each patient's Table "
                             "5.3 scenario; or a TOML requirement file), with its 95 %% "
                             "Clopper-Pearson interval; exit 3 when it is below --min-yield")
    parser.add_argument("--min-yield", type=float, default=1.0, metavar="F",
                        help="with --requirements: the least acceptable yield in [0, 1] "
                             "(default 1: every patient must pass)")
    parser.set_defaults(func=run)


def run(args) -> int:
    out = check_out(args, suffixes=(".npz",))
    if not 0.0 <= args.min_yield <= 1.0:
        raise ValueError(f"--min-yield must be in [0, 1], got {args.min_yield:g}")
    requirements = requirement_set(args.requirements)
    from ..montecarlo import monte_carlo

    p = load_params(args)
    chunks = -(-args.patients // (args.chunk_size or DEFAULT_CHUNK_SIZE))
    with engine_from_args(args, tasks=max(chunks, 1)) as engine:
        result = monte_carlo(p, n=args.patients, model=args.model, dispersion=args.dispersion,
                             seed=args.seed, t_final=args.t_final, dt=args.dt,
                             distribution=args.distribution, feedforward=args.feedforward,
                             histories=out is not None and not args.no_histories,
                             engine=engine)
    summary = result.summary()
    if requirements is None:
        print(summary.to_json() if args.json else summary, flush=True)
    else:
        yield_ = result.pass_rate(requirements)
        if args.json:
            import json

            print(json.dumps({"summary": json.loads(summary.to_json()),
                              "pass_rate": yield_.to_dict()}, indent=2, allow_nan=False),
                  flush=True)
        else:
            print(summary, "", yield_, sep="\n", flush=True)
    if out is not None:
        path = result.save(out)
        if not args.json:
            print(f"\nsaved {result.n} patients to {path} ({result.elapsed:.2f} s run)")
    if requirements is not None and yield_.rate < args.min_yield:
        import sys

        print(f"armctl montecarlo: yield {100 * yield_.rate:.4g} % < --min-yield "
              f"{100 * args.min_yield:.4g} % (exit {EXIT_NOT_MET})", file=sys.stderr)
        return EXIT_NOT_MET
    return EXIT_OK

