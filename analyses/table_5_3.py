"""Reproduces Table 5.3: settling time and overshoot of every DOF at z0 = 5, 15, 25 cm.

Runs the Table 5.3 scenario (arm released from its equilibrium under z0,
eq. 3.51, settling to the unforced equilibrium, eq. 3.52) with Table 5.2's
parameters for the linear and the nonlinear model under the three step-metric
definitions, and prints them side by side with the thesis (the tables of
docs/reproduction.md). With --json, writes the numbers to OUTDIR/table_5_3.json.

Usage: python analyses/table_5_3.py [OUTDIR] [--json]
"""

import argparse
import json
from pathlib import Path

import armctl
from armctl.metrics import DEFINITIONS
from armctl.thesis import TABLE_5_3, TABLE_5_3_Z0

Z0 = TABLE_5_3_Z0


def markdown(table) -> str:
    """Thesis versus armctl, one markdown table (deviations in % of the thesis)."""
    head = ("| DOF | z0 [cm] | ts thesis [s] | ts armctl [s] | dev. | "
            "OS thesis [%] | OS armctl [%] | dev. |")
    lines = [head, "|" + "---|" * 8]
    for dof in armctl.DOFS:
        for z0 in Z0:
            ts_t, os_t = TABLE_5_3[z0][dof]
            m = table.get(z0, dof)
            lines.append(
                f"| {dof} | {100 * z0:g} | {ts_t:.4f} | {m.settling_time:.4f} | "
                f"{100 * (m.settling_time / ts_t - 1):+.1f} % | {os_t:.4f} | "
                f"{m.overshoot:.4f} | {100 * (m.overshoot / os_t - 1):+.1f} % |")
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir", nargs="?", default="analyses/output",
                        help="directory for the figures (default analyses/output, ignored by git)")
    parser.add_argument("--json", action="store_true", help="also write table_5_3.json")
    args = parser.parse_args(argv)
    p = armctl.ArmParameters.thesis()
    results = {}
    for model in ("linear", "nonlinear"):
        base = armctl.step_table(p, z0=Z0, model=model)   # simulate once per model
        for definition in DEFINITIONS:
            tab = base.with_definition(definition)
            results[(model, definition)] = tab
            print(f"\n### {model} model, definition {definition!r}\n")
            print(markdown(tab))
    if args.json:
        out = Path(args.outdir)
        out.mkdir(parents=True, exist_ok=True)
        thesis = {dof: [list(TABLE_5_3[z][dof]) for z in Z0] for dof in armctl.DOFS}
        doc = {"thesis": thesis,
               "armctl": [tab.to_dict() for tab in results.values()]}
        (out / "table_5_3.json").write_text(json.dumps(doc, indent=2))
        print(f"wrote {out / 'table_5_3.json'}")
    return results


if __name__ == "__main__":
    main()
