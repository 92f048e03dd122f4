"""The report's controller sections: the sampled-data laws that run, and the ideal designs.

Its record is in :data:`armctl.report.sections.REGISTRY`; the cells and tables
are made with :func:`armctl.report.sections.table` and ``T`` (:class:`armctl.report.html.Cells`).
"""

from __future__ import annotations

import math

from ..thesis import TORQUE_LIMIT

__all__ = ["compute_controllers", "compute_sampled", "view_controllers", "view_sampled"]

#: The torque limit as the report's text writes it.
_LIMIT = f"{TORQUE_LIMIT:g} N·m"


def _controller_key(name):
    return name.lower().replace(" ", "_")


def compute_controllers(p, ctx):
    """The section's data: the ideal rows and the flags; its figure."""
    from ..comparison import compare_controllers
    from ..engine import Engine
    from .sections import flag

    cmp = compare_controllers(p, n=ctx.patients, seed=ctx.seed, engine=Engine(quiet=True),
                              open_loop=ctx.shared("monte_carlo", p)[0], sample_time=None)
    rows = {_controller_key(r.name): dict(r.to_dict(), gain_margin_kind=(
        "nan" if math.isnan(r.gain_margin) else "inf" if math.isinf(r.gain_margin)
        else "finite")) for r in cmp.rows}
    out = {"n": ctx.patients, "seed": ctx.seed, "order": list(rows), "rows": rows,
           "settings": cmp.to_dict()["settings"]}
    out["flags"] = [flag("unstable", f"{r.n - r.stable} of {r.n} patients unstable under "
                                     f"{r.name} (ideal)") for r in cmp.rows if r.stable < r.n]
    return out, {"controllers_errors": cmp.plot()}


def compute_sampled(p, ctx):
    """The sampled-data laws and the open loop on the Monte Carlo's patients; the flags."""
    from ..engine import Engine
    from ..patients import sample_patients
    from ..sampled import compare_sampled
    from .sections import flag

    out = compare_sampled(p, sample_patients(p, ctx.patients, seed=ctx.seed), seed=ctx.seed,
                          engine=Engine(quiet=True)).to_dict()
    out["flags"] = [flag("unstable", f"{n - k} of {n} patients unstable on the sampled-data "
                                     f"loop of {r['controller']}")
                    for r in out["rows"] for k, n in [_stable(r)] if k < n]
    return out, {}


def view_sampled(R, T):
    """One table: every sampled-data law and the open loop."""
    return [_sampled_table(R["sampled"], T)]


def view_controllers(R, T):
    """The ideal designs' final errors and robustness."""
    from .sections import table

    d, units = R["controllers"], R["units"]["dofs"]
    # Angles in degrees, as in the sampled-data table.
    shown = {dof: ("deg", math.degrees(1.0)) if u == "rad" else (u, 1.0)
             for dof, u in units.items()}
    t1_rows, t2_rows = [], []
    for key in d["order"]:
        b = f"controllers.rows.{key}"
        name = T.text(d["rows"][key]["name"] + " (ideal)")
        t1_rows.append([name] + [T.num(f"{b}.final_errors.{dof}.p99", scale=shown[dof][1])
                                 for dof in units]
                       + [T.num(f"{b}.final_errors.theta.max", scale=shown["theta"][1])])
        gm = {"inf": T.text("∞ (no phase crossover)"), "nan": T.text("none (no loop)")}
        row = d["rows"][key]
        t2_rows.append([name, T.num(f"{b}.stable", fail=row["stable"] < row["n"]),
                        *T.nums(b, ("peak_torque", "at_limit")),
                        gm.get(row.get("gain_margin_kind")) or T.num(f"{b}.gain_margin"),
                        *T.nums(b, ("phase_margin", "transmissibility_peak", "noise_rms_torque",
                                    "settling_time.theta", "overshoot.theta"))])
    t1 = table("table-controllers-final",
               f"Ideal: continuous-time designs on ideal measurements. Final errors over "
               f"{d['n']} patients: p99 of |e| per DOF and max |θ error|",
               ["controller"] + [f"p99 {dof} [{shown[dof][0]}]" for dof in units]
               + [f"max theta [{shown['theta'][0]}]"], t1_rows)
    t2 = table("table-controllers-robustness",
               "Ideal: stable patients, peak torque [N·m], fraction at the limit, margins "
               "at the torque input of the continuous loop (GM [-]: ∞ when the phase never "
               "crosses −180°, none for the open loop; PM [deg]), z0 → θ peak [rad/m], RMS "
               "torque from sensor noise [N·m], nominal θ settling time [s] and overshoot [%]",
               ["controller", "stable", "peak |T|", "at limit", "GM", "PM", "z0→θ peak",
                "noise RMS T", "ts θ", "OS θ"], t2_rows)
    return [t1, t2]


def _stable(row) -> tuple[int, int]:
    """(stable, patients) of a sampled-data row's "k/n"."""
    k, n = row["stable"].split("/")
    return int(k), int(n)


def _sampled_table(sd, T):
    from ..sampled.comparison import COLUMNS
    from .sections import table

    rows = []
    for i, r in enumerate(sd["rows"]):
        k, n = _stable(r)
        rows.append([T.text(r["controller"])] + [
            T.num(f"sampled.rows.{i}.{key}", scale=scale) if scale is not None
            else T.fail(r[key]) if k < n else T.text(r[key]) for key, _, scale in COLUMNS])
    return table("table-controllers-sampled",
                 f"Sampled-data laws, the loop that runs, over {sd['patients']} patients "
                 f"({sd['hardware']}): final θ error (also in encoder counts), peak torque, "
                 f"time at the {_LIMIT} limit, the RMS torque the sensors cause, chattering "
                 "(mean |ΔT| per sample) with the sensors and with exact readings, gain and "
                 "phase margins of the discrete loop broken at the torque command (delay "
                 "and actuator included), patients stable on their own discrete loop "
                 "(armctl.sampled; docs/sampled.md)",
                 ["law"] + [h for _, h, _ in COLUMNS], rows)
