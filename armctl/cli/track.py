"""``armctl track``: feedforward elbow torque and reference tracking (thesis section 5.4)."""

from __future__ import annotations

import json
import sys

from .. import thesis
from .._validate import CONTROLLERS, MODELS
from . import (
    EXIT_NOT_MET,
    EXIT_UNSTABLE,
    add_params_option,
    check_out,
    check_plot,
    load_params,
    save_figure,
)

__all__ = ["register", "run", "track_summary"]

# Exit statuses (armctl.cli): the torque exceeds the limit -> EXIT_NOT_MET (3,
# the result is printed in full); the simulated arm is unstable ->
# EXIT_UNSTABLE (4, the result is printed flagged "UNSTABLE").
EXIT_TORQUE_LIMIT = EXIT_NOT_MET


def register(sub) -> None:
    parser = sub.add_parser(
        "track", help="feedforward torque and reference tracking (Figs. 5.14-5.24)",
        description="Design the reference trajectories and the feedforward elbow torque "
                    "(eqs. 4.3-4.19) for the arm released from its equilibrium under z0, "
                    "apply the torque to the simulated arm, open loop or with a feedback "
                    "controller, and print the peak torque and the tracking errors at the "
                    f"knots. Exit status {EXIT_TORQUE_LIMIT} when the torque exceeds "
                    f"--torque-limit, {EXIT_UNSTABLE} when the simulated arm is unstable.")
    add_params_option(parser)
    parser.add_argument("--z0", type=float, default=0.15, metavar="M",
                        help="excitation removed at t = 0 [m] (default 0.15)")
    parser.add_argument("--model", choices=MODELS, default=None,
                        help="simulated arm (default linear; nonlinear with --controller, "
                             "whose closed loop is simulated on eq. 3.43)")
    parser.add_argument("--feedforward", "--design", dest="feedforward", choices=MODELS,
                        default=None,
                        help="model of the references and torque (default: --model); "
                             "--design is the old name")
    parser.add_argument("--t-final", type=float, default=1.0, metavar="S",
                        help="simulated horizon [s] (default 1)")
    parser.add_argument("--torque-limit", "--limit", dest="torque_limit", type=float,
                        default=thesis.TORQUE_LIMIT, metavar="NM",
                        help="torque limit [N·m] (default 60, section 5.5); exceeding it is "
                             f"reported with exit status {EXIT_TORQUE_LIMIT}")
    parser.add_argument("--controller", choices=CONTROLLERS + ("none",), default="none",
                        help="feedback controller added to the feedforward torque on the "
                             "nonlinear arm (default none: the thesis's open loop)")
    parser.add_argument("--solve-ivp-method", default=None, metavar="METHOD",
                        help="scipy solve_ivp method of the nonlinear arm (default RK45, "
                             "LSODA with --controller; Radau, BDF or LSODA for very stiff "
                             "parameters)")
    parser.add_argument("--json", action="store_true", help="print a JSON summary")
    parser.add_argument("--plot", metavar="FILE", default=None,
                        help="save the reference-versus-simulated figure (.png, .pdf, .svg; "
                             "checked before the run)")
    parser.add_argument("--save", metavar="FILE", default=None,
                        help="save the signals (.csv or .npz; checked before the run)")
    parser.set_defaults(func=run)


def track_summary(res, arm) -> dict:
    """Settings, peak torque and errors at 0.35 s and t_final, as plain Python data.

    ``arm`` is the arm model of the run (``p.model``): its DOF names and units.
    """
    from .._io import jsonable

    dofs = arm.dofs
    marks = sorted({t for t in (0.35, 1.0, float(res.timepts[-1]))
                    if res.timepts[0] <= t <= res.timepts[-1]})
    return jsonable({
        "status": res.status, "max_pole_real_per_s": res.max_pole_real,
        "controller": res.controller,
        "model": res.model, "design": res.design, "z0_m": res.z0,
        "t_final_s": float(res.timepts[-1]),
        "peak_torque_Nm": res.feedforward.peak,
        "peak_time_s": res.feedforward.peak_time,
        "torque_limit_Nm": res.feedforward.limit,
        "within_limit": res.feedforward.within_limit,
        "arm": arm.name,
        "errors": {f"{t:g}": dict(zip(dofs, res.error_at(t).tolist(), strict=True))
                   for t in marks},
        "max_abs_error_after_0.35s": dict(zip(dofs, res.max_error(0.35).tolist(), strict=True))
        if res.timepts[-1] >= 0.35 else None,
        "units": dict(arm.dof_units),
    })


def run(args) -> int:
    import warnings

    from ..tracking import UnstableSystemWarning, track

    if args.controller != "none" and args.model == "linear":
        raise ValueError(f"--controller {args.controller} needs the nonlinear arm (the closed "
                         "loop is simulated on eq. 3.43); leave out --model linear")
    model = args.model or ("linear" if args.controller == "none" else "nonlinear")
    # every output checked before the run, not after
    save, plot = check_out(args, "save", suffixes=(".csv", ".npz")), check_plot(args)
    p = load_params(args)
    with warnings.catch_warnings():
        # The status is printed with the result; no Python warning on stderr.
        warnings.simplefilter("ignore", UnstableSystemWarning)
        res = track(p, z0=args.z0, model=model, feedforward=args.feedforward,
                    t_final=args.t_final, torque_limit=args.torque_limit,
                    controller=args.controller,
                    solve_ivp_method=args.solve_ivp_method or (
                        "LSODA" if args.controller != "none" else "RK45"))
    if args.json:
        print(json.dumps(track_summary(res, p.model), indent=2, allow_nan=False))
    else:
        print(res)
    if save is not None:
        print(f"signals written to {res.save(save)}", file=sys.stderr)
    if plot is not None:
        import matplotlib
        matplotlib.use("Agg")
        save_figure(res.plot(), plot)
    if not res.ok:
        print(f"armctl track: error: the simulated {res.model} arm is unstable (pole at "
              f"{res.max_pole_real:+.4g} 1/s); the errors above grow without bound",
              file=sys.stderr)
        return EXIT_UNSTABLE
    # A torque above the limit is a result, not an error: report it, exit 0
    # unless it matters to a script (exit status 3).
    return 0 if res.feedforward.within_limit else EXIT_TORQUE_LIMIT
