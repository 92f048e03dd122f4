"""Generated numbers of docs/optimization.md and the README's optimisation paragraph.

Runs today's optimizer from Table 5.2 and from the ten seeded random starts
(about 30 s); every block below is filled from those runs, with only what holds on
any machine: another BLAS kernel changes the last bits of the evaluations and so
the path and the local optimum reached (docs/optimization.md).
"""

from __future__ import annotations

import functools
import math

import armctl
from armctl.params import DESIGN_PARAMETERS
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


def _below(x, limits, unit):
    """``x`` as the first of ``limits`` above it: the digits no last-bit difference changes."""
    for lim in limits:
        if x < lim:
            return f"below {lim:g} {unit}"
    return f"{x:.3g} {unit}"


def _passes(res):
    return res.feasible and res.check.passed


def table_5_2_run() -> str:
    # what holds on any machine (docs/optimization.md, "Same design on every machine?"):
    # the start's objective (an evaluation), feasibility, the re-check, rounded bounds of
    # the worst metrics; not the path (iterations, designs, the optimum reached)
    res = _from_table_5_2()
    ts, os_ = _worst(res)
    ratio = res.history.objective[0] / res.objective
    lines = [
        f"From it SLSQP reaches a design that {'is' if res.feasible else 'is NOT'} feasible "
        f"and {'passes' if res.check.passed else 'FAILS'} the re-simulation of the full "
        f"Table 5.3 scenario at z0 = 5, 15 and 25 cm (`result.check`); the objective falls "
        f"from {res.history.objective[0]:.4g} (Table 5.2) "
        f"{'more than a hundredfold' if ratio > 100 else f'by a factor {ratio:.3g}'}. "
        f"The worst settling time of the optimum is {_below(ts, (0.05, 0.1), 's')}, the "
        f"largest overshoot {_below(os_, (10.0, 15.0), '%')}.",
    ]
    return "\n".join(lines + _bounds_table(res, DESIGN_PARAMETERS, "Table 5.2"))


def _bounds_table(res, names, start):
    """Markdown rows: each parameter of ``names``, its start value and its bounds."""
    lines = ["", f"| parameter | {start} | bounds |", "|---|---|---|"]
    for name in names:
        lo, hi = res.bounds[name]
        lines.append(f"| {name} [{res.params.UNITS[name]}] | {_g(getattr(res.start, name))} | "
                     f"{_g(lo, 4)} – {_g(hi, 4)} |")
    return lines


def random_starts() -> str:
    rows = [("Table 5.2", _from_table_5_2())] + [(f"seed {s}", r)
                                                 for s, r in zip(SEEDS, _starts(), strict=True)]
    lines = ["| start | objective at the start | feasible | passes the re-simulation |",
             "|---|---|---|---|"]
    worst_ts, worst_os = 0.0, 0.0
    for label, r in rows:
        ts, os_ = _worst(r)
        worst_ts, worst_os = max(worst_ts, ts), max(worst_os, os_)
        lines.append(f"| {label} | {r.history.objective[0]:.4g} | {r.feasible} | "
                     f"{r.check.passed} |")
    n_ok = sum(_passes(r) for r in _starts())
    objs = [r.objective for r in _starts()]
    decades = round(math.log10(max(objs) / min(objs)))
    lines += ["", f"{n_ok} of {len(SEEDS)} random starts end feasible and pass the "
                  f"re-simulation; over all of them, Table 5.2 and all three z0 the worst "
                  f"settling time is {_below(worst_ts, (0.05, 0.1), 's')}, the largest "
                  f"overshoot {_below(worst_os, (10.0, 15.0), '%')}. The local optima differ: "
                  f"the largest objective of the ten is about "
                  f"{10 ** decades:g} times the smallest (to the nearest power of ten)."]
    return "\n".join(lines)


@functools.cache
def _arm6():
    return armctl.optimize_parameters(armctl.arm_model("arm6").defaults())


def arm6() -> str:
    # as table_5_2_run: feasibility, the re-check and rounded bounds, not the path
    res = _arm6()
    model = res.params.model
    ts, os_ = _worst(res)
    ratio = res.history.objective[0] / res.objective
    added = [n for n in model.design if n not in DESIGN_PARAMETERS]
    lines = [
        f"`armctl.optimize_parameters(armctl.arm_model(\"arm6\").defaults())` optimises all "
        f"{len(model.design)} design parameters of the six-DOF arm (Table 5.2's fifteen and "
        f"{', '.join(added)}) over the {len(model.dofs)} coordinates "
        f"({', '.join(model.dofs)}), with the same requirements and the bounds of its "
        f"description. From its defaults SLSQP reaches a design that "
        f"{'is' if res.feasible else 'is NOT'} feasible and "
        f"{'passes' if res.check.passed else 'FAILS'} the re-simulation at z0 = 5, 15 and "
        f"25 cm; the objective falls "
        f"{'more than a hundredfold' if ratio > 100 else f'by a factor {ratio:.2g}'}, the "
        f"worst settling time is {_below(ts, (0.05, 0.1), 's')}, the largest overshoot "
        f"{_below(os_, (10.0, 15.0), '%')}.",
    ]
    return "\n".join(lines + _bounds_table(res, added, "default"))


def readme() -> str:
    n_ok = sum(_passes(r) for r in _starts())
    return (f"From ten seeded random starts {n_ok} of 10 designs meet every requirement at "
            f"z0 = 5, 15 and 25 cm (`tests/test_optimize.py::test_robust_from_random_starts`).")


BLOCKS = {
    "optimization.table52_check": table_5_2_check,
    "optimization.table52": table_5_2_run,
    "optimization.starts": random_starts,
    "optimization.arm6": arm6,
    "readme.optimization": readme,
}

if __name__ == "__main__":  # pragma: no cover
    for fn in BLOCKS.values():
        print(fn(), "\n")
