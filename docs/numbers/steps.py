"""Generated blocks of docs/reproduction.md (and the README's step-metrics sentence).

Every number the page quotes comes from one of these functions, run on
today's armctl; Table 5.3's from ``armctl.thesis``. About 3 s in total (the
nonlinear tables dominate).
"""

from __future__ import annotations

import contextlib
import io
import warnings
from functools import cache

import numpy as np

import armctl
from armctl.linear import linear_matrices, modal_free_response
from armctl.metrics import DEFINITIONS, step_metrics
from armctl.model import equilibrium, load_vector, stiffness_matrix
from armctl.nonlinear import nonlinear_equilibrium
from armctl.thesis import TABLE_5_3, TABLE_5_3_Z0

DOFS = armctl.DOFS
_SHOWN = {"z1": "z1", "z2": "z2", "z3": "z3", "y1": "y1", "theta": "θ"}
_MAIN = ("z1", "z2", "z3", "theta")


@cache
def _tables():
    p = armctl.ArmParameters.thesis()
    out = {}
    for model in ("linear", "nonlinear"):
        base = armctl.step_table(p, z0=TABLE_5_3_Z0, model=model)
        for d in DEFINITIONS:
            out[model, d] = base.with_definition(d)
    return out


def _dev(ours, theirs):
    return 100.0 * (ours / theirs - 1.0)


def _signed(x, fmt):
    return f"{x:{fmt}}".replace("-", "−")


def example() -> str:
    m = _tables()["linear", "matlab-r2021a"].get(0.15, "z1")
    thesis = TABLE_5_3[0.15]["z1"][0]
    return "\n".join([
        "```python",
        "import armctl",
        "tab = armctl.step_table(armctl.ArmParameters.thesis(), z0=(0.05, 0.15, 0.25))",
        f'tab.get(0.15, "z1").settling_time               # {m.settling_time:.4f} s '
        f"(thesis: {thesis:.4f} s)",
        'tab.status                                      # "settled" (see "Unstable and '
        'unsettled designs")',
        "```",
    ])


def linear_table() -> str:
    tab = _tables()["linear", "matlab-r2021a"]
    lines = ["| DOF | z0 [cm] | ts thesis [s] | ts armctl [s] | dev. | OS thesis [%] | "
             "OS armctl [%] | dev. |", "|---|---|---|---|---|---|---|---|"]
    worst = []
    for dof in DOFS:
        name = f"**{dof}**" if dof == "y1" else _SHOWN[dof]
        for z in TABLE_5_3_Z0:
            ts_t, os_t = TABLE_5_3[z][dof]
            m = tab.get(z, dof)
            dts, dos = _dev(m.settling_time, ts_t), _dev(m.overshoot, os_t)
            fmt = ".0f" if abs(dos) >= 100 else ".1f"
            lines.append(f"| {name} | {100 * z:g} | {ts_t:.4f} | {m.settling_time:.4f} | "
                         f"{_signed(dts, '+.1f')} % | {os_t:.4f} | {m.overshoot:.4f} | "
                         f"{_signed(dos, '+' + fmt)} % |")
            if dof in _MAIN:
                worst += [(abs(dts), dts, "settling time", dof, z),
                          (abs(dos), dos, "overshoot", dof, z)]
    worst.sort(reverse=True)
    top = worst[0]
    theta_os = max(abs(_dev(tab.get(z, "theta").overshoot, TABLE_5_3[z]["theta"][1]))
                   for z in TABLE_5_3_Z0)
    lines += ["", f"z1, z2, z3 and θ reproduce within {top[0]:.2f} % (largest: {top[3]}'s "
                  f"{top[2]} at {100 * top[4]:g} cm, {_signed(top[1], '+.2f')} %; θ's "
                  f"overshoot, +{theta_os:.1f} %). y1 does not reproduce."]
    return "\n".join(lines)


def settling_all() -> str:
    t = _tables()
    cols = [("linear", d) for d in DEFINITIONS] + [("nonlinear", d) for d in DEFINITIONS]
    lines = ["| DOF | z0 [cm] | thesis | lin. R2021a | lin. MATLAB | lin. p-c | "
             "nonlin. R2021a | nonlin. MATLAB | nonlin. p-c |",
             "|---|---|---|---|---|---|---|---|---|"]
    for dof in DOFS:
        for z in TABLE_5_3_Z0:
            cells = " | ".join(f"{t[c].get(z, dof).settling_time:.4f}" for c in cols)
            lines.append(f"| {_SHOWN[dof]} | {100 * z:g} | {TABLE_5_3[z][dof][0]:.4f} | "
                         f"{cells} |")
    return "\n".join(lines)


def _g(x):
    """Four significant digits, at most three decimals (as the overshoot table prints)."""
    return f"{x:.4g}" if abs(x) >= 10 else f"{x:.3f}"


def overshoot_all() -> str:
    t = _tables()
    same = all(  # to the digits printed
        _g(t[m, d].get(z, dof).overshoot) == _g(t[m, "matlab-r2021a"].get(z, dof).overshoot)
        for m in ("linear", "nonlinear") for d in DEFINITIONS for z in TABLE_5_3_Z0
        for dof in DOFS)
    head = ("Overshoot [%] (the three definitions agree here: with yinit = 0 all measure the "
            "excursion past\nyfinal relative to |yfinal|):" if same else
            "Overshoot [%] (definition \"matlab-r2021a\"):")
    lines = [head, "", "| DOF | z0 [cm] | thesis | linear | nonlinear |", "|---|---|---|---|---|"]
    for dof in DOFS:
        for z in TABLE_5_3_Z0:
            lin = t["linear", "matlab-r2021a"].get(z, dof).overshoot
            nl = t["nonlinear", "matlab-r2021a"].get(z, dof).overshoot
            lines.append(f"| {_SHOWN[dof]} | {100 * z:g} | {TABLE_5_3[z][dof][1]:.3f} | "
                         f"{_g(lin)} | {_g(nl)} |")
    return "\n".join(lines)


def _ratio(values, digits):
    """``1 : a : b`` of ``values`` relative to the first."""
    return " : ".join(["1"] + [f"{x / values[0]:.{digits}f}" for x in values[1:]])


def _mm(x, digits=2):
    return _signed(1e3 * x, f".{digits}f")


def _printed_erratum_table():
    """Table 5.3's linear metrics with the printed load entry −k4·L·sin θ̃ (erratum 1)."""
    p = armctl.ArmParameters.thesis()
    K = stiffness_matrix(p)
    wrong = np.zeros(5)
    wrong[2] = p.k4 * p.L * (np.cos(p.theta_nom) - np.sin(p.theta_nom))

    def eq(z0):
        return np.linalg.solve(K, load_vector(p, z0=z0) + wrong)

    A, _ = linear_matrices(p)
    t = np.linspace(0.0, 1.0, 10001)
    qf = eq(0.0)
    out = {}
    for z in TABLE_5_3_Z0:
        x0 = np.concatenate([eq(z) - qf, np.zeros(5)])
        y = modal_free_response(A, x0, t, outputs=5) + qf[:, None]
        out[z] = step_metrics(t, y)
    return qf, out


def discussion() -> str:
    t = _tables()
    p = armctl.ArmParameters.thesis()
    lin = t["linear", "matlab-r2021a"]
    nl = t["nonlinear", "matlab-r2021a"]
    th = {dof: [TABLE_5_3[z][dof] for z in TABLE_5_3_Z0] for dof in DOFS}

    # the convention: z1's settling time under the fixed-band definitions
    z1_m = [t["linear", "matlab"].get(z, "z1").settling_time for z in TABLE_5_3_Z0]
    r = lin.responses[0.05]
    theta_dev = np.abs(r.outputs[4] - r.outputs[4, -1]).max()
    theta_band = 0.02 * abs(r.outputs[4, -1])
    theta_m5 = t["linear", "matlab"].get(0.05, "theta").settling_time

    # grid convergence: the optimizer's grid (0.5 ms on [0, 0.3] s)
    coarse = armctl.step_table(p, z0=TABLE_5_3_Z0, timepts=np.linspace(0.0, 0.3, 601))
    grid = max(abs(_dev(coarse.get(z, d).settling_time, lin.get(z, d).settling_time))
               for z in TABLE_5_3_Z0 for d in DOFS)

    z1_os = [x[1] for x in th["z1"]]
    y1_os = [x[1] for x in th["y1"]]

    # y1 of the linear model
    qf = equilibrium(p)
    y1_start = [equilibrium(p, z0=z)[3] for z in TABLE_5_3_Z0]
    y1_peak = [lin.get(z, "y1").peak for z in TABLE_5_3_Z0]
    qf_wrong, wrong = _printed_erratum_table()
    wrong_y1 = [wrong[z][3].overshoot for z in TABLE_5_3_Z0]
    wrong_theta = _dev(wrong[0.15][4].overshoot, TABLE_5_3[0.15]["theta"][1])
    lin_theta = _dev(lin.get(0.15, "theta").overshoot, TABLE_5_3[0.15]["theta"][1])

    # nonlinear y1 and theta
    nq = nonlinear_equilibrium(p)
    nq_z = [nonlinear_equilibrium(p, z0=z) for z in TABLE_5_3_Z0]
    y1_excited = sorted((q[3] for q in nq_z), key=abs)
    nl_y1 = [nl.get(z, "y1").overshoot for z in TABLE_5_3_Z0]
    nl_theta = [nl.get(z, "theta").overshoot for z in TABLE_5_3_Z0]
    nl_main = max(abs(_dev(nl.get(z, d).overshoot, TABLE_5_3[z][d][1])) for z in TABLE_5_3_Z0
                  for d in ("z1", "z2", "z3"))
    nl_main = max(nl_main, max(abs(_dev(nl.get(z, d).settling_time, TABLE_5_3[z][d][0]))
                               for z in TABLE_5_3_Z0 for d in ("z1", "z2", "z3")))
    lin_theta_move = abs(equilibrium(p, z0=0.25)[4] - equilibrium(p, z0=0.05)[4])
    th_os = [x[1] for x in th["theta"]]
    theta_max = max(abs(_dev(lin.get(z, "theta").overshoot, TABLE_5_3[z]["theta"][1]))
                    for z in TABLE_5_3_Z0)
    y1_os_max = max(lin.get(z, "y1").overshoot for z in TABLE_5_3_Z0)
    ts_th = [x[0] for x in th["z1"]]
    ts_var = 100 * max((max(x[0] for x in th[d]) / min(x[0] for x in th[d]) - 1)
                       for d in _MAIN)
    z1_ts = ", ".join(f"{x:.4f}" for x in ts_th)

    return f"""\
**The convention is identified.** Only `"matlab-r2021a"` on the absolute signals gives settling
times that hardly change with z0, as the thesis's do. Under `"matlab"` and `"python-control"` the
band is 2 % of |yfinal|, a fixed width, while the excursion grows with z0, so the settling times
grow from {z1_m[0]:.3f} s to {z1_m[-1]:.3f} s for z1 (and are {theta_m5:g} for θ at 5 cm, whose
whole excursion, {theta_dev:.3f} rad, lies inside 2 % of |yfinal| = {theta_band:.4f} rad). The
overshoots do not discriminate between the definitions.

**The thesis's settling times carry sampling error.** For the linear model the deviation from the
final equilibrium is exactly proportional to z0, so under the R2021a definition (band relative to
the peak error) the settling time is *exactly* independent of z0 and the overshoot exactly
proportional to it (tested: `test_linear_settling_independent_of_z0_overshoot_proportional`). The
thesis's settling times vary by up to {ts_var:.0f} % with z0 (z1: {z1_ts} s), which can only
come from its numerical output grid (MATLAB `stepinfo` on an `ode45` output, variable step, no
interpolation between samples). armctl interpolates the band crossing between samples of a 0.1 ms
grid; its values are converged (the optimizer's 0.5 ms grid agrees to {grid:.2f} %). This is why
the test tolerance is 4.1 %. The thesis's overshoots of z1 scale as {_ratio(z1_os, 3)}, as they
must.

**y1 does not reproduce under any convention or model.** The thesis's y1 overshoots
({", ".join(f"{x:.2f}" for x in y1_os)} %) grow as {_ratio(y1_os, 2)}, not in proportion to z0, and
its settling times ({", ".join(f"{x[0]:.4f}" for x in th["y1"])} s) vary although they must not.
No linear response can produce that under any of the three definitions (each measures the
overshoot relative to a z0-independent |yfinal|), so the thesis's y1 row did not come from the same
linear simulation as its other rows. armctl's own values are large because the unforced
equilibrium of y1 is tiny: row 4 of eq. (3.52) gives y1 = −m3 g/k5 − L sin θ̃ − L cos θ̃ θ_e =
{_mm(qf[3])} mm (a small difference of millimetre-sized terms), while y1 starts at
{", ".join(_mm(x) for x in y1_start[:-1])} and {_mm(y1_start[-1])} mm and peaks at
{", ".join(_mm(x) for x in y1_peak[:-1])} and {_mm(y1_peak[-1])} mm before settling; a
percentage of {_mm(qf[3])} mm is then large and very sensitive to the parameters. Using the
printed load entry −k4 L sin θ̃ of eqs. (3.51)/(3.52) instead of the correct cos θ̃ (erratum 1 of
`armctl.thesis.ERRATA`) makes it worse (y1 equilibrium {_mm(qf_wrong[3])} mm, overshoots
{" / ".join(f"{x:.0f}" for x in wrong_y1)} %) and moves θ's overshoot away from the thesis
({_signed(wrong_theta, '+.0f')} % instead of {_signed(lin_theta, '+.1f')} %). The nonlinear
model's y1 barely moves (its unforced equilibrium is {_mm(nq[3], 3)} mm, the excited ones
{_mm(y1_excited[0], 3)} to {_mm(y1_excited[-1], 3)} mm), giving
{min(nl_y1):.1f}–{max(nl_y1):.1f} %, also not the thesis.

**The thesis's table is the linear model's.** With the nonlinear model (eq. 3.43, its own
equilibria) z1, z2, z3 still agree within {nl_main:.1f} % (the horizontal chain is
nearly linear), but θ's overshoot nearly vanishes ({min(nl_theta):.3f}–{max(nl_theta):.3f} %
against {min(th_os):.2f}–{max(th_os):.2f} %): the nonlinear equilibrium of θ hardly depends on z0
({_signed(nq_z[0][4], '.5f')} rad at z0 = 5 cm, {_signed(nq_z[-1][4], '.5f')} rad at 25 cm),
whereas the linear one moves by {lin_theta_move:.3f} rad. The thesis's θ row matches the linear
model to {theta_max:.1f} %.

**Consequence for the optimisation.** With Table 5.2's parameters the linear model violates the
overshoot requirement of Table 3.1 (< 15 %) for y1 at every z0 (up to {y1_os_max:.0f} %), so
Table 5.2 is not a feasible point of armctl's version of the optimisation problem; see
`docs/optimization.md`."""


def unstable_example() -> str:
    p = armctl.ArmParameters.thesis().replace(k4=50000.0, kt=100.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tab = armctl.step_table(p, z0=0.15)
    theta_end = tab.responses[0.15].outputs[4, -1]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        print(tab)
    return "\n".join([
        "```console",
        "$ armctl step --params unstable.toml --z0 0.15     # k4 = 50000 N/m, kt = 100 N·m/rad",
        buf.getvalue().rstrip("\n"),
        f"armctl step: warning: {tab.status}: " + "; ".join(tab.flags()),
        "$ echo $?",
        "4",
        "```",
        "",
        f"(θ reaches {_signed(theta_end, '.2g')} rad at t = 1 s; issue 10 found the same "
        "table reported as settled, with exit status 0.)",
    ])


def readme_summary() -> str:
    tab = _tables()["linear", "matlab-r2021a"]
    worst = max(abs(_dev(getattr(tab.get(z, d), k), TABLE_5_3[z][d][i]))
                for z in TABLE_5_3_Z0 for d in _MAIN
                for i, k in enumerate(("settling_time", "overshoot")))
    return f"""\
`--definition` chooses between `matlab-r2021a` (the thesis's: yinit = 0, band 2 % of the peak
error), `matlab` (current MATLAB: band 2 % of |yfinal − yinit|) and `python-control` (exactly
`control.step_info`). Table 5.3's z1, z2, z3 and θ reproduce within {worst:.1f} %; y1 does not,
under any definition or model — [`docs/reproduction.md`](docs/reproduction.md) has the side-by-side
tables. An unstable design, or one that has not settled by `--t-final`, is flagged (ts = inf,
status "unstable" / "not settled") and `armctl step` exits 4."""


def readme_step_output() -> str:
    text = str(_tables()["linear", "matlab-r2021a"]).splitlines()
    cut = lambda line: line[:55].rstrip() + " | ..."  # noqa: E731 (the first z0 only)
    return "\n".join([
        "```console",
        "$ armctl step                                    # linear model, MATLAB R2021a "
        "stepinfo definition",
        text[0], cut(text[1]), cut(text[3]), "...",
        "$ armctl step --model nonlinear --definition python-control --z0 0.15 --json",
        "```",
    ])


BLOCKS = {
    "reproduction.example": example,
    "reproduction.linear_table": linear_table,
    "reproduction.settling_all": settling_all,
    "reproduction.overshoot_all": overshoot_all,
    "reproduction.discussion": discussion,
    "reproduction.unstable": unstable_example,
    "readme.step_summary": readme_summary,
    "readme.step_output": readme_step_output,
}
