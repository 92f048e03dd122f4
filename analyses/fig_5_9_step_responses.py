"""Reproduces Figs. 5.9-5.13: displacements of the optimised arm against time at z0 = 5, 15, 25 cm.

The Table 5.3 scenario for the optimised design (optimize_parameters from
Table 5.2) and, for comparison, for Table 5.2 itself; one figure per DOF
(hand, forearm, horizontal elbow, vertical elbow, elbow angle), metrics with
the "matlab-r2021a" definition printed alongside. The curves are drawn by
``StepTable.plot``.

Usage: python analyses/fig_5_9_step_responses.py [OUTDIR] [--params FILE]

(--params: an optimised design written by ``armctl optimize --out`` instead
of optimising here.)
"""

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import armctl  # noqa: E402
from armctl.thesis import NOMINAL_Z0, TABLE_5_3_Z0  # noqa: E402

FIGURES = {"z1": "fig_5_9_hand", "z2": "fig_5_10_forearm", "z3": "fig_5_11_elbow",
           "y1": "fig_5_12_vertical_elbow", "theta": "fig_5_13_elbow_angle"}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("outdir", nargs="?", default="analyses/output",
                        help="directory for the figures (default analyses/output, ignored by git)")
    parser.add_argument("--t-max", type=float, default=0.15, help="plotted time span [s]")
    parser.add_argument("--params", default=None, help="optimised design (TOML) to plot")
    args = parser.parse_args(argv)
    out = Path(args.outdir)
    out.mkdir(parents=True, exist_ok=True)
    thesis = armctl.ArmParameters.thesis()
    if args.params is None:
        optimised = armctl.optimize_parameters(thesis, z0=NOMINAL_Z0).params
    else:
        optimised = armctl.ArmParameters.load(args.params)
    tables = {"Table 5.2": armctl.step_table(thesis, z0=TABLE_5_3_Z0),
              "optimised": armctl.step_table(optimised, z0=TABLE_5_3_Z0)}
    for label, tab in tables.items():
        print(f"\n{label}:\n{tab}")
    for dof, name in FIGURES.items():
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.4), sharey=False)
        for ax, (label, tab) in zip(axes, tables.items(), strict=True):
            tab.plot(axes=[ax], dofs=[dof], t_max=args.t_max, title=f"{label}: {dof}")
        fig.tight_layout()
        fig.savefig(out / f"{name}.png", dpi=110)
        plt.close(fig)
        print(f"wrote {out / (name + '.png')}")
    return tables


if __name__ == "__main__":
    main()
