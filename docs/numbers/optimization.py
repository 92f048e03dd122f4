"""Generated numbers of docs/optimization.md and the README's optimisation paragraph.

Runs today's optimizer from Table 5.2 and from the ten seeded random starts
(about 6 s); every block below is filled from those runs.
"""

from __future__ import annotations

import functools

import armctl
from armctl.model import DOFS
from armctl.params import DESIGN_PARAMETERS, PARAMETER_UNITS
from armctl.thesis import TABLE_5_3_Z0

SEEDS = range(10)


@functools.cache
def _from_table_5_2():
    return armctl.optimize_parameters(armctl.ArmParameters.thesis())


@functools.cache
def _starts():
    return [armctl.optimize_parameters(armctl.random_start(s)) for s in SEEDS]


def _worst(res):
    # the result's own re-check: the full Table 5.3 simulation at 5, 15, 25 cm
    rows = res.check.rows
    assert {r.z0 for r in rows} == set(TABLE_5_3_Z0)
    ts = max(r.value for r in rows if r.requirement == "settling time")
    os_ = max(r.value for r in rows if r.requirement == "overshoot")
    return ts, os_


def _g(x, digits=5):
    return f"{x:.{digits}g}"


def table_5_2_check() -> str:
    c = armctl.check(armctl.ArmParameters.thesis(), armctl.THESIS_DESIGN_REQUIREMENTS)
    return "```text\n" + c.failure_text() + "\n```"


def table_5_2_run() -> str:
    res = _from_table_5_2()
    ts, os_ = _worst(res)
    m = res.multipliers
    active = [(f"{DOFS[i]}'s {name.replace('_', ' ')}", float(v[0, i]))
              for name, v in (m or {}).items() for i in range(5) if v[0, i] > 0]
    mult = ("all ten are 0" if m is not None and not active else
            "not reported (the best feasible iterate was returned)" if m is None else
            "0 except " + ", ".join(f"{v:.2g} for {k}" for k, v in active))
    lines = [
        f"From it SLSQP reaches, in {res.nit} iterations and {res.nfev:,} simulated designs "
        f"(message: \"{res.message}\"), the objective {res.objective:.4f} "
        f"(from {res.history.objective[0]:.4g}):",
        "",
        "| parameter | Table 5.2 | optimised | bounds |",
        "|---|---|---|---|",
    ]
    for name in DESIGN_PARAMETERS:
        lo, hi = res.bounds[name]
        lines.append(f"| {name} [{PARAMETER_UNITS[name]}] | {_g(getattr(res.start, name))} | "
                     f"{_g(getattr(res.params, name))} | {_g(lo, 4)} – {_g(hi, 4)} |")
    at_lower = [n for n in ("m1", "m2", "m3")
                if getattr(res.params, n) <= res.bounds[n][0] * 1.001]
    lines += [
        "",
        f"Re-simulated on the full Table 5.3 scenario (`armctl step --params`, z0 = 5, 15, "
        f"25 cm), the worst settling time is {ts * 1e3:.1f} ms and the largest overshoot "
        f"{os_:.2f} %. Masses at (within 0.1 % of) their lower anthropometric bound: "
        f"{', '.join(at_lower) if at_lower else 'none'}. SLSQP's Lagrange multipliers of the "
        f"ten constraints: {mult}.",
    ]
    return "\n".join(lines)


def random_starts() -> str:
    rows = [("Table 5.2", _from_table_5_2())] + [(f"seed {s}", r)
                                                 for s, r in zip(SEEDS, _starts(), strict=True)]
    lines = ["| start | success | feasible | nit | nfev | objective | worst ts [s] | "
             "worst OS [%] | feasibility phase | best earlier iterate |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    worst_ts, worst_os, n_ok = 0.0, 0.0, 0
    for label, r in rows:
        ts, os_ = _worst(r)
        ok = r.feasible and ts < 0.1 and os_ < 15.0
        n_ok += ok and label != "Table 5.2"
        worst_ts, worst_os = max(worst_ts, ts), max(worst_os, os_)
        lines.append(f"| {label} | {r.success} | {r.feasible} | {r.nit} | {r.nfev} | "
                     f"{r.objective:.4f} | {ts:.4f} | {os_:.3f} | "
                     f"{'yes' if 'feasibility phase' in r.message else 'no'} | "
                     f"{'yes' if 'best feasible' in r.message else 'no'} |")
    objs = [r.objective for r in _starts()]
    lines += ["", f"{n_ok} of {len(SEEDS)} random starts end feasible and pass the "
                  f"re-simulation; the worst case over all of them and all three z0 is "
                  f"ts = {worst_ts:.3f} s, OS = {worst_os:.1f} %. The local optima differ "
                  f"(objective {min(objs):.3f}–{max(objs):.3f})."]
    return "\n".join(lines)


def readme() -> str:
    n_ok = sum(r.feasible and r.check.passed for r in _starts())
    return (f"From ten seeded random starts {n_ok} of 10 designs meet every requirement at "
            f"z0 = 5, 15 and 25 cm (`tests/test_optimize.py::test_robust_from_random_starts`).")


BLOCKS = {
    "optimization.table52_check": table_5_2_check,
    "optimization.table52": table_5_2_run,
    "optimization.starts": random_starts,
    "readme.optimization": readme,
}

if __name__ == "__main__":  # pragma: no cover
    for fn in BLOCKS.values():
        print(fn(), "\n")
