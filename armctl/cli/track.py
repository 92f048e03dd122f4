"""``armctl track``: feedforward elbow torque and open-loop tracking (thesis section 5.4)."""

from __future__ import annotations

import json
import sys

from ..model import DOF_UNITS, DOFS
from ..tracking import track
from . import add_params_option, load_params

__all__ = ["register", "run", "track_summary"]


def register(sub) -> None:
    parser = sub.add_parser(
        "track", help="feedforward torque and reference tracking (Figs. 5.14-5.24)",
        description=__doc__)
    add_params_option(parser)
    parser.add_argument("--z0", type=float, default=0.15, metavar="M",
                        help="excitation removed at t = 0 [m] (default 0.15)")
    parser.add_argument("--model", choices=("linear", "nonlinear"), default="linear",
                        help="simulated arm (default linear)")
    parser.add_argument("--design", choices=("linear", "nonlinear"), default=None,
                        help="model of the references and torque (default: --model)")
    parser.add_argument("--t-final", type=float, default=1.0, metavar="S",
                        help="simulated horizon [s] (default 1)")
    parser.add_argument("--limit", type=float, default=60.0, metavar="NM",
                        help="torque limit [N·m] (default 60); exceeding it is reported")
    parser.add_argument("--json", action="store_true", help="print a JSON summary")
    parser.add_argument("--plot", metavar="FILE", default=None,
                        help="save the reference-versus-simulated figure (PNG, PDF, SVG)")
    parser.add_argument("--save", metavar="FILE", default=None,
                        help="save the signals (.csv or .npz)")
    parser.set_defaults(func=run)


def track_summary(res) -> dict:
    """Settings, peak torque and errors at 0.35 s and t_final, as plain Python data."""
    marks = sorted({t for t in (0.35, 1.0, float(res.timepts[-1]))
                    if res.timepts[0] <= t <= res.timepts[-1]})
    return {
        "model": res.model, "design": res.design, "z0_m": res.z0,
        "t_final_s": float(res.timepts[-1]),
        "peak_torque_Nm": res.feedforward.peak,
        "peak_time_s": res.feedforward.peak_time,
        "torque_limit_Nm": res.feedforward.limit,
        "within_limit": res.feedforward.within_limit,
        "errors": {f"{t:g}": dict(zip(DOFS, res.error_at(t).tolist(), strict=True))
                   for t in marks},
        "max_abs_error_after_0.35s": dict(zip(DOFS, res.max_error(0.35).tolist(), strict=True))
        if res.timepts[-1] >= 0.35 else None,
        "units": dict(DOF_UNITS),
    }


def run(args) -> int:
    p = load_params(args)
    res = track(p, z0=args.z0, model=args.model, design=args.design, t_final=args.t_final,
                limit=args.limit)
    if args.json:
        print(json.dumps(track_summary(res), indent=2))
    else:
        print(res)
    if args.save:
        print(f"signals written to {res.save(args.save)}", file=sys.stderr)
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        fig = res.plot()
        fig.savefig(args.plot, dpi=120)
        print(f"figure written to {args.plot}", file=sys.stderr)
        import matplotlib.pyplot as plt
        plt.close(fig)
    # A torque above the limit is a result, not an error: report it, exit 0
    # unless it matters to a script (exit status 3).
    return 0 if res.feedforward.within_limit else 3
