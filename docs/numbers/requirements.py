"""Generated numbers of docs/requirements.md and docs/testing.md."""

from __future__ import annotations

import json
from pathlib import Path

import armctl
from armctl.patients import sample_patients

HERE = Path(__file__).resolve().parent
FRESH_PATIENTS, FRESH_SEED = 10_000, 1


def testing_failure() -> str:
    c = armctl.check(armctl.ArmParameters.thesis(), armctl.THESIS_DESIGN_REQUIREMENTS)
    return "```text\nAssertionError: " + c.failure_text() + "\n```"


def thesis_check() -> str:
    c = armctl.check(armctl.ArmParameters.thesis(), armctl.THESIS_DESIGN_REQUIREMENTS)
    return "```text\n" + str(c) + "\n```"


def robust() -> str:
    doc = json.loads((HERE / "robust_design.json").read_text(encoding="utf-8"))
    reqs = armctl.RequirementSet.from_dict(doc["requirements"])
    lines = [f"Tightening the settling-time requirement (overshoot < 15 %, both at z0 = "
             f"{100 * doc['z0']:g} cm), the nominal optimum from Table 5.2 and its yield on "
             f"{doc['scan_patients']:,} patients at ±6 % (seed {doc['scan_seed']}):", "",
             "| settling time bound [s] | optimum feasible | iterations | yield |",
             "|---|---|---|---|"]
    for row in doc["scan"]:
        lines.append(f"| {row['settling_max']:g} | {row['feasible']} | {row['nit']} | "
                     f"{100 * row['yield']:.1f} % |")
    r = doc["robust"]
    lines += ["", f"At **{reqs.name}** the nominal optimum's yield is below 90 %. The robust "
                  f"optimum (`robust={{'n': {r['n']}, 'dispersion': {r['dispersion']}, "
                  f"'seed': {r['seed']}}}`: the same requirements imposed on {r['n']} seeded "
                  f"patients besides the nominal arm; {doc['robust_optimum']['nit']} "
                  f"iterations, \"{doc['robust_optimum']['message']}\") against the nominal "
                  f"one, each on a fresh {FRESH_PATIENTS:,}-patient sample (seed "
                  f"{FRESH_SEED}, ±6 %, every patient's own Table 5.3 scenario):", "",
              "| design | objective (eq. 3.53, scaled) | yield | 95 % Clopper–Pearson "
              "interval | failing patients |", "|---|---|---|---|---|"]
    for key, label in (("nominal", "nominal optimum"), ("robust_optimum", "robust optimum")):
        p = armctl.ArmParameters.from_dict(doc[key]["params"])
        y = armctl.pass_rate(sample_patients(p, n=FRESH_PATIENTS, seed=FRESH_SEED), reqs)
        lo, hi = y.interval
        lines.append(f"| {label} | {doc[key]['objective']:.4f} | {100 * y.rate:.2f} % | "
                     f"[{100 * lo:.2f}, {100 * hi:.2f}] % | {len(y.failing):,} |")
    f_nom, f_rob = doc["nominal"]["objective"], doc["robust_optimum"]["objective"]
    if f_rob <= f_nom:
        lines += ["", "Here the robust optimum is also the better local optimum of the nominal "
                      "objective: SLSQP from Table 5.2 stopped early on the tight bound, the "
                      "scenario constraints led it to another optimum; robustness cost "
                      "nothing in this case (it usually costs objective, as a constraint "
                      "set that contains the nominal one must)."]
    else:
        lines += ["", f"The robustness costs {f_rob - f_nom:.4f} in the scaled objective."]
    return "\n".join(lines)


def sensitivity() -> str:
    lines = []
    for kwargs, what in (
            ({"outputs": "equilibrium", "n": 2048},
             "the nonlinear arm's unforced static equilibrium (eq. 3.43, the default model)"),
            ({"outputs": "equilibrium", "model": "linear", "n": 512},
             "the linear model's point K⁻¹F (eq. 3.52), not an equilibrium of the nonlinear "
             "arm"),
            ({"outputs": "step", "n": 512}, "the Table 5.3 step metrics (linear model)")):
        r = armctl.sensitivity(seed=0, **kwargs)
        at = f", z0 = {r.settings['z0']:g} m" if kwargs["outputs"] == "step" else ""
        lines += [f"**{what[0].upper()}{what[1:]}**: Sobol, N = {r.n} ({r.evaluations:,} "
                  f"evaluations{at}, seed 0); {r.verdict}. The three "
                  f"parameters with the largest total index ST (± its 95 % half-width) per "
                  f"output:", "", "| output | 1st | 2nd | 3rd |", "|---|---|---|---|"]
        for o in r.indices:
            cells = [f"{name} {r.index_text(o, name)}" for name, *_ in r.ranked(o, 3)]
            lines.append(f"| {o} | " + " | ".join(cells) + " |")
        if r.constant:
            lines += ["", f"Constant over the sample (no indices): {', '.join(r.constant)}."]
        lines.append("")
    return "\n".join(lines[:-1])


BLOCKS = {
    "requirements.sensitivity": sensitivity,
    "requirements.robust": robust,
    "testing.failure": testing_failure,
    "requirements.thesis_check": thesis_check,
}
